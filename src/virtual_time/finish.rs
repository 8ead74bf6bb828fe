//! After a virtual-time run's loop: the writer's, the bus's and the bench side's reports
//! gathered into summary.json (with its `step` section), step.json, series.csv and plots.
//! No timing reports: deadlines say nothing in virtual time.

use super::master::Master;
use super::{StepError, StepReport, VirtualRun};
use crate::bench_side::BenchSide;
use crate::realtime::report::{run_summary, BusSection, JournalSection, WatchdogSection};
use crate::realtime::writer::WriterOutput;
use crate::realtime::{RealtimeOptions, RealtimeSummary};
use anyhow::Context;
use dct_can::link::LinkCounts;
use dct_can::LinkReport;
use dct_model::DriveLineOutputs;
use dct_rt::StopReason;
use dct_scenario::Scenario;
use dct_tcu::can_tcu::node::NodeReport;
use std::path::Path;
use std::thread::JoinHandle;
use std::time::Duration;

/// The step report's file in the run directory.
pub const STEP_FILE: &str = "step.json";

/// How the loop ended.
pub struct Ended {
    pub stop_reason: StopReason,
    pub error: Option<StepError>,
    pub wall: Duration,
    /// The in-process TCU's report, or why there is none.
    pub peer: (Option<NodeReport>, Option<String>),
}

/// Gathers and writes every report; hands back the run.
pub fn finish<B: BenchSide>(
    dir: &Path,
    scenario: &Scenario,
    opts: &RealtimeOptions,
    mut master: Master<'_, B>,
    writer: JoinHandle<WriterOutput>,
    initial: &DriveLineOutputs,
    ended: Ended,
) -> anyhow::Result<VirtualRun> {
    master.close_records();
    let mut out = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    let mut report = std::mem::take(&mut master.report);
    let journal_error = out.finish_journal(report.records_lost);
    let log_error = master.log.finish();
    report.finish(ended.wall, master.shares, scenario.tick_s());
    report.error = ended.error.clone();
    let bench = master.core.bench();
    let (tcu, tcu_error) = ended.peer;
    let bus = BusSection {
        link: master_link(master.bus_name(), &report, log_error.is_some()),
        bench: bench.bus_report(),
        tcu,
        tcu_error,
        tx_refused: 0,
        rx_latency: None,
    };
    let journal = JournalSection {
        file: crate::journal::JOURNAL_FILE.into(),
        ticks: out.ticks,
        frames: out.frames,
        records_dropped: report.records_lost,
        error: journal_error,
    };
    let peer_gap = crate::realtime::report::peer_max_frame_gap(&bus);
    let summary = RealtimeSummary {
        run: run_summary(scenario, report.wall_s, &mut out, initial),
        // 0: virtual time, no wall period.
        time_scale: 0.0,
        bus,
        watchdog: watchdog_section(
            ended.stop_reason,
            out.safe_state_tick,
            bench.health().is_silent(),
        ),
        journal,
        tcu_fault_reports: out.tcu_fault_reports,
        // The bench is the time master: it is never late for the TCU.
        bench_faults: crate::realtime::StallLog::none(),
        peer_max_frame_gap: peer_gap,
        safe_state_from_s: out.safe_state_tick.map(|k| k as f64 * scenario.tick_s()),
        step: Some(report),
        // The step report has where the wall time went.
        cpu: None,
        plant_step_us: None,
    };
    crate::rundir::write_json(&dir.join("summary.json"), &summary).context("summary.json")?;
    crate::rundir::write_json(&dir.join(STEP_FILE), &summary.step).context(STEP_FILE)?;
    crate::realtime::write_series_and_plots(dir, scenario, &summary, out.series, opts.plots)?;
    Ok(VirtualRun {
        dir: dir.to_path_buf(),
        summary,
        error: ended.error,
    })
}

/// The link section of a virtual-time run: no link threads, the master counts the frames
/// itself (the TCU's in, the bench's out), and a candump log it could not write is a log
/// error.
fn master_link(iface: &str, report: &StepReport, log_failed: bool) -> LinkReport {
    LinkReport {
        iface: iface.to_string(),
        fd: false,
        counts: LinkCounts {
            rx_frames: report.tcu_frames,
            tx_frames: report.bench_frames,
            log_errors: u64::from(log_failed),
            ..LinkCounts::default()
        },
        ..LinkReport::default()
    }
}

/// The watchdog section of a virtual-time run: no deadlines, so no misses and no policy
/// actions; how the run stopped and whether the TCU was silent at its end.
fn watchdog_section(
    stop_reason: StopReason,
    safe_state_tick: Option<u64>,
    tcu_silent_at_end: bool,
) -> WatchdogSection {
    WatchdogSection {
        stop_reason,
        deadline_misses: 0,
        max_consecutive_misses: 0,
        safe_state_tick,
        tcu_silent_at_end,
        policy_actions: dct_rt::watchdog::PolicyActions::default(),
    }
}
