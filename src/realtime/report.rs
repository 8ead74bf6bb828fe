//! The run summary of a real-time run (`summary.json`: `sim`'s fields plus the bus,
//! watchdog and journal sections), the live status line and the hang report.

use super::sim_task::LiveBench;
use super::writer::WriterOutput;
use crate::frames::BenchFramesSummary;
use crate::summary::{EnergySummary, RunSummary};
use dct_can::LinkReport;
use dct_model::DriveLineOutputs;
use dct_rt::{LiveStatus, PolicyActions, StopReason, TimingReport};
use dct_scenario::{BenchFaultSource, Scenario};
use dct_tcu::can_tcu::node::NodeReport;
use serde::Serialize;
use std::path::Path;
use std::sync::atomic::Ordering;

/// The `bus` section of summary.json.
#[derive(Serialize)]
pub struct BusSection {
    pub link: LinkReport,
    /// The bench side's receive supervision, transmit counts and fallback.
    pub bench: Option<BenchFramesSummary>,
    /// The built-in TCU's own report, when it ran here.
    pub tcu: Option<NodeReport>,
    /// Why the built-in TCU has no report (its node failed or panicked).
    pub tcu_error: Option<String>,
    /// Frames the sim thread could not queue for sending.
    pub tx_refused: u64,
    /// The TCU's frames, from their arrival (the bus's timestamp: the kernel's for
    /// SocketCAN) to the start of the tick that applied them, wall µs: the bench's input
    /// latency. None when none came (or in virtual time, where the master applies them).
    pub rx_latency: Option<dct_can::FrameLatency>,
}

/// The `watchdog` section of summary.json.
#[derive(Serialize)]
pub struct WatchdogSection {
    pub stop_reason: StopReason,
    pub deadline_misses: u64,
    pub max_consecutive_misses: u64,
    pub safe_state_tick: Option<u64>,
    pub tcu_silent_at_end: bool,
    pub policy_actions: PolicyActions,
}

/// The `journal` section of summary.json.
#[derive(Serialize)]
pub struct JournalSection {
    pub file: String,
    pub ticks: u64,
    pub frames: u64,
    /// Records lost on the full queue to the writer: the journal cannot be replayed.
    pub records_dropped: u64,
    pub error: Option<String>,
}

/// summary.json of a real-time run: `sim`'s fields plus bus, watchdog and journal.
#[derive(Serialize)]
pub struct RealtimeSummary {
    #[serde(flatten)]
    pub run: RunSummary,
    pub time_scale: f64,
    pub bus: BusSection,
    pub watchdog: WatchdogSection,
    pub journal: JournalSection,
    /// Times the TCU's status frames went from no fault flag to some.
    pub tcu_fault_reports: u64,
    /// The bench's own faults: where it ran later than the TCU's timeouts tolerate.
    pub bench_faults: super::StallLog,
    /// The TCU's frames as the bench's supervision saw them: the longest gap between two
    /// frames of one message (the one most over its cycle), simulated ms.
    pub peer_max_frame_gap: Option<FrameGap>,
    /// From when (simulated s) the bench held its safe state to the end of the run.
    pub safe_state_from_s: Option<f64>,
    /// Virtual-time runs: the step report (it replaces the timing reports).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step: Option<crate::virtual_time::StepReport>,
    /// Real-time runs: the bench's share of a CPU (every thread in timing.json `thread_cpu`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu: Option<CpuSection>,
    /// Real-time runs: the model's step in each tick (the driver, the commands in force and
    /// the plant's `DriveLine::step`), wall us, the same figures as timing.json `exec_us`:
    /// what of the tick's execution is the model; the rest is the bench's own work (frames,
    /// records). Per tick it is part of the tick, so each figure is at most `exec_us`'s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_step_us: Option<dct_rt::Summary>,
}

/// The `cpu` section of summary.json: how much of a CPU the sim thread and the bench's helper
/// threads took over the run (1.0 = one whole CPU), what a TCU on the same machine is left.
#[derive(Serialize)]
pub struct CpuSection {
    pub sim_share: f64,
    pub helpers_share: f64,
    /// The busiest helper thread (its name, CPU ms and share).
    pub busiest_helper: Option<dct_rt::ThreadCpu>,
    /// How it was measured: `schedstat` (ns), `stat` (10 ms ticks) or empty (not measured).
    pub source: String,
}

impl CpuSection {
    fn of(r: &dct_rt::ThreadCpuReport) -> Self {
        CpuSection {
            sim_share: r.sim_share,
            helpers_share: r.helpers_share,
            busiest_helper: r.busiest_helper.clone(),
            source: r.source.clone(),
        }
    }
}

/// The longest gap between two frames of one of the peer's messages.
#[derive(Serialize)]
pub struct FrameGap {
    pub message: String,
    pub gap_ms: f64,
}

/// "  final gear 4  100.1 km/h  frames journaled 8500", and the safe state if there was one.
pub fn final_line(s: &RealtimeSummary) -> String {
    format!(
        "  final gear {}  {:.1} km/h  frames journaled {}{}",
        s.run.final_gear,
        s.run.final_vehicle_speed_km_h,
        s.journal.frames,
        match s.watchdog.safe_state_tick {
            Some(k) => format!("  SAFE STATE from tick {k}"),
            None => String::new(),
        }
    )
}

/// The TCU message most over its cycle in the bench's supervision, and its longest gap.
pub(crate) fn peer_max_frame_gap(bus: &BusSection) -> Option<FrameGap> {
    bus.bench.as_ref().and_then(|b| {
        b.supervision.max_gap().map(|(gap_ms, m)| FrameGap {
            message: m.to_string(),
            gap_ms,
        })
    })
}

pub(super) fn status_line(s: &LiveStatus, dt_s: f64, live: &LiveBench) -> String {
    format!(
        "sim {:8.3} s  gear {}  misses {:>6} (max run {})  lag max {:8.1} us{}",
        s.ticks as f64 * dt_s,
        live.gear.load(Ordering::Relaxed),
        s.deadline_misses,
        s.max_miss_run,
        s.max_lag_us,
        if live.safe_state.load(Ordering::Relaxed) || s.safe_state {
            "  SAFE STATE"
        } else {
            ""
        },
    )
}

/// Plain lines on what the bench did to the run: its faults (stalls past the TCU's
/// timeouts) and the safe state it latched, each with the simulated time it began.
pub fn bench_state_lines(s: &RealtimeSummary) -> Vec<String> {
    state_lines(
        &s.bench_faults,
        s.safe_state_from_s,
        s.peer_max_frame_gap.as_ref(),
    )
}

fn state_lines(
    b: &super::StallLog,
    safe_state_from_s: Option<f64>,
    peer_max_frame_gap: Option<&FrameGap>,
) -> Vec<String> {
    let mut lines = Vec::new();
    if let Some(first) = b.episodes.first() {
        let longest = b.episodes.iter().map(|f| f.max_lag_ms).fold(0.0, f64::max);
        let late = match first.source {
            BenchFaultSource::Tick => format!("the bench ran {:.1} ms late", first.max_lag_ms),
            BenchFaultSource::Link => format!(
                "the bench's frames reached the bus {:.1} ms late (its ticks on time)",
                first.max_lag_ms
            ),
            BenchFaultSource::Receive => format!(
                "the bench applied the TCU's frames {:.1} ms after they arrived (its ticks on \
                 time)",
                first.max_lag_ms
            ),
        };
        lines.push(format!(
            "  BENCH FAULT: from {:.3} s {late}, past the TCU's timeouts ({}); {} such \
             stretch(es), the longest {longest:.1} ms{}: what the TCU did from then on is the \
             bench's doing, its verdicts are INVALID",
            first.start_s,
            first.timeouts_crossed.join(", "),
            b.episodes.len() as u64 + b.episodes_not_recorded,
            match b.tolerated_lag_ms {
                Some(t) => format!(" (tolerated: {t} ms)"),
                None => String::new(),
            }
        ));
    }
    if let Some(t) = safe_state_from_s {
        lines.push(format!(
            "  SAFE STATE from {t:.3} s to the end of the run (clutches open, forks neutral): \
             nothing after it counts towards a PASS"
        ));
    }
    if let Some(g) = peer_max_frame_gap {
        lines.push(format!(
            "  the TCU's longest frame gap: {:.1} ms ({})",
            g.gap_ms, g.message
        ));
    }
    lines
}

/// A tick never returned after an abort: say so on stderr and in `hung.json` (the other
/// reports need the loop's end and cannot be written), then exit when asked to.
pub(super) fn report_hung(path: &Path, h: &dct_rt::hang_guard::Hung, exit_code: Option<i32>) {
    let doc = serde_json::json!({
        "error": "a tick did not return after the watchdog's abort: the run is hung",
        "aborted_by": h.aborted_by.name(),
        "waited_after_abort_ms": h.waited_ns as f64 / 1e6,
        "last_status": h.status,
    });
    let written = serde_json::to_string_pretty(&doc)
        .map_err(std::io::Error::other)
        .and_then(|t| std::fs::write(path, t));
    eprintln!(
        "\nerror: tick {} did not return {:.1} s after the watchdog aborted the run ({}); {}",
        h.status.ticks,
        h.waited_ns as f64 / 1e9,
        h.aborted_by.name(),
        match written {
            Ok(()) => format!("wrote {}", path.display()),
            Err(e) => format!("could not write {}: {e}", path.display()),
        }
    );
    if let Some(code) = exit_code {
        // The exit skips destructors: undo `--tune` here.
        dct_rt::tune::restore_active();
        std::process::exit(code);
    }
}

/// summary.json of a real-time run from what the loop, the writer and the bus reported.
#[allow(clippy::too_many_arguments)]
pub(super) fn realtime_summary(
    scenario: &Scenario,
    timing: &TimingReport,
    out: &mut WriterOutput,
    initial: &DriveLineOutputs,
    bus: BusSection,
    tcu_silent_at_end: bool,
    journal: JournalSection,
    bench_faults: super::StallLog,
) -> RealtimeSummary {
    let peer_max_frame_gap = peer_max_frame_gap(&bus);
    let run = run_summary(scenario, timing.wall_duration_s, out, initial);
    RealtimeSummary {
        run,
        time_scale: timing.time_scale,
        bus,
        watchdog: WatchdogSection {
            stop_reason: timing.stop_reason,
            deadline_misses: timing.deadline_misses,
            max_consecutive_misses: timing.max_consecutive_misses,
            safe_state_tick: out.safe_state_tick,
            tcu_silent_at_end,
            policy_actions: timing.policy_actions.clone(),
        },
        journal,
        tcu_fault_reports: out.tcu_fault_reports,
        bench_faults,
        peer_max_frame_gap,
        safe_state_from_s: out.safe_state_tick.map(|k| k as f64 * scenario.tick_s()),
        step: None,
        cpu: Some(CpuSection::of(&timing.thread_cpu)),
        plant_step_us: None,
    }
}

/// `sim`'s fields of a bus run's summary, from what the writer gathered.
pub(crate) fn run_summary(
    scenario: &Scenario,
    wall_s: f64,
    out: &mut WriterOutput,
    initial: &DriveLineOutputs,
) -> RunSummary {
    let end_s = out.ticks as f64 * scenario.tick_s();
    let final_out = out.last_outputs.unwrap_or(*initial);
    RunSummary {
        scenario: scenario.name.clone(),
        duration_s: end_s,
        wall_s,
        rate_hz: scenario.rate_hz,
        meshes: std::mem::take(&mut out.meshes),
        phases: std::mem::take(&mut out.phases),
        shifts: std::mem::take(&mut out.shifts),
        launches: std::mem::take(&mut out.launches),
        final_gear: out.last_tcu.current_gear,
        final_vehicle_speed_km_h: final_out.vehicle_speed_m_s * 3.6,
        energy: EnergySummary::between(&initial.energy, &final_out.energy),
        stats_window_s: None,
        driver: None,
        modes: crate::summary::scenario_modes(scenario),
    }
}

/// The console summary of a real-time run: timing, grants, the end state.
pub fn print_console_summary(r: &super::RealtimeRun) {
    let t = &r.timing;
    let s = &r.summary;
    println!(
        "{}: {:.3} s simulated in {:.3} s wall (time scale {}), stop: {:?}",
        s.run.scenario, s.run.duration_s, t.wall_duration_s, t.time_scale, t.stop_reason
    );
    println!(
        "  ticks {}  deadline misses {} ({:.2e})  max consecutive {}  max lag {:.1} us",
        t.ticks, t.deadline_misses, t.miss_rate, t.max_consecutive_misses, t.max_lag_us
    );
    println!(
        "  wake latency p99 {:.1} us  p99.9 {:.1} us  max {:.1} us;  exec p50 {:.1} us  p99 {:.1} us  max {:.1} us",
        t.wake_latency_us.p99,
        t.wake_latency_us.p999,
        t.wake_latency_us.max,
        t.exec_us.p50,
        t.exec_us.p99,
        t.exec_us.max
    );
    println!(
        "  SCHED_FIFO {}  SCHED_DEADLINE {}  mlockall {}  idle poll {}  affinity {}  queue overflows {}",
        t.grants.sched_fifo.granted,
        t.grants.sched_deadline.granted,
        t.grants.mlockall.granted,
        t.grants.idle_poll.granted,
        t.grants.affinity.granted,
        t.queue_overflows
    );
    println!("  {}", t.thread_cpu.summary_line());
    if let Some(r) = &t.recurring_stalls {
        println!("  recurring stalls: {}", r.detail);
    }
    println!("{}", final_line(s));
    for line in bench_state_lines(s) {
        println!("{line}");
    }
    if let Some(e) = &s.journal.error {
        eprintln!("warning: journal: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::{state_lines, FrameGap};
    use crate::realtime::StallLog;
    use dct_scenario::{BenchFault, BenchFaultSource};

    #[test]
    fn the_bench_state_lines_read_as_plain_sentences() {
        let mut log = StallLog::none();
        log.tolerated_lag_ms = Some(4.0);
        log.episodes.push(BenchFault {
            start_s: 0.13,
            length_s: 0.01,
            max_lag_ms: 4.3,
            timeouts_crossed: vec!["BENCH_ClutchFb 6 ms".into()],
            ..BenchFault::default()
        });
        let gap = FrameGap {
            message: "TCU_ClutchCmd".into(),
            gap_ms: 14.7,
        };
        let lines = state_lines(&log, Some(2.5), Some(&gap));
        assert_eq!(
            lines,
            [
                "  BENCH FAULT: from 0.130 s the bench ran 4.3 ms late, past the TCU's timeouts \
                 (BENCH_ClutchFb 6 ms); 1 such stretch(es), the longest 4.3 ms (tolerated: 4 ms): \
                 what the TCU did from then on is the bench's doing, its verdicts are INVALID",
                "  SAFE STATE from 2.500 s to the end of the run (clutches open, forks neutral): \
                 nothing after it counts towards a PASS",
                "  the TCU's longest frame gap: 14.7 ms (TCU_ClutchCmd)",
            ]
        );
        assert!(state_lines(&StallLog::none(), None, None).is_empty());
        log.episodes[0].source = BenchFaultSource::Link;
        assert_eq!(
            state_lines(&log, None, None),
            [
                "  BENCH FAULT: from 0.130 s the bench's frames reached the bus 4.3 ms late (its \
                 ticks on time), past the TCU's timeouts (BENCH_ClutchFb 6 ms); 1 such \
                 stretch(es), the longest 4.3 ms (tolerated: 4 ms): what the TCU did from then \
                 on is the bench's doing, its verdicts are INVALID"
            ]
        );
    }
}
