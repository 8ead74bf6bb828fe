//! Real-time runs (`dct-bench run`): the plant on the executive's sim thread, the TCU on a
//! bus (the built-in reference TCU on the in-process virtual bus, or a real one on
//! SocketCAN), a writer thread for the journal, the series and the summary statistics.
//!
//! - [`setup`]: the run directory and `config.json`, the bus and the TCU's thread;
//! - [`sim_task`]: what the sim thread does each tick;
//! - [`writer`]: the writer thread (journal, phases, series);
//! - [`report`]: `summary.json`'s sections, the status line, the hang report;
//! - [`tcu_node`]: where the TCU is, and the built-in one.

pub mod late_receipts;
pub mod report;
pub mod setup;
pub mod sim_task;
pub mod stall_watch;
pub mod tcu_node;
pub mod writer;

pub use crate::tick_record::TickRecord;
pub use report::{BusSection, JournalSection, RealtimeSummary, WatchdogSection};
pub use sim_task::{
    LiveBench, Record, SilentAfterCatchUp, SimTask, TaskEnd, CATCH_UP_LAG_US,
    SILENT_GRACE_AFTER_CATCH_UP_US,
};
pub use stall_watch::{reference_tcu_timeouts, StallLog, StallWatch};
pub use tcu_node::{
    builtin_can_tcu, builtin_tcu, builtin_tcu_silent_from, TcuNode, TcuNodeEnv, TcuPlacement,
};

use crate::bench_side::BenchSide;
use anyhow::Context;
use dct_rt::{Clock, LiveStatus, Policy, RtConfig, RtShared, TimingReport};
use dct_scenario::{Scenario, TcuClock};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// The candump -L log of both directions, in the run directory.
pub const CANDUMP_FILE: &str = "candump.log";
/// Records the sim thread may be ahead of the writer: 5 s at 10 kHz (~58 MB, allocated
/// and locked at start), so a writer delayed by a loaded machine catches up instead of
/// the journal losing ticks (a dropped record ends what replay can check).
pub const RECORD_QUEUE: usize = 50_000;
/// The same queue in virtual time, where the master blocks on a full queue (nobody is late
/// there): it only smooths the writer's naps and flushes. With the real-time queue's 58 MB
/// a 0.1 s virtual-time run took 99 ms of wall time natively, with this one 37-50 ms (medians
/// of 15 runs each), and a loaded TCG VM spent seconds in that set-up, on every run.
pub const VIRTUAL_RECORD_QUEUE: usize = 4_096;

/// The executive's settings for a bench run when the scenario has no `[rt]` table: the
/// executive's defaults, but a warning on deadline misses and the safe state when the TCU
/// goes silent.
pub fn bench_rt_defaults() -> RtConfig {
    let mut c = RtConfig::default();
    c.watchdog.deadline_miss.policy = Policy::Warn;
    c.watchdog.silent_tcu.policy = Policy::SafeState;
    c
}

/// No real-time privileges and a sleeping wait: for tests and shared machines, where the
/// figures do not matter and spinning would take a core from everyone else.
pub fn unprivileged(rt: &mut RtConfig) {
    rt.sched_fifo_priority = 0;
    rt.mlockall = false;
    rt.pin_cpu = false;
    rt.spin_margin_us = Some(0.0);
}

/// SCHED_FIFO priority of the bus threads and the built-in TCU: below the sim thread, above
/// everything else. On a loaded machine a CFS thread can wait longer than a TCU message's
/// timeout (6 ms), and the TCU would look silent without being at fault.
pub fn bus_priority(rt: &RtConfig) -> u8 {
    rt.sched_fifo_priority.saturating_sub(10)
}

/// Gives the calling thread SCHED_FIFO `priority` (nothing for 0); threads it spawns
/// inherit it. A refusal is a warning (from dct-rt), not an error.
pub(crate) fn fifo_for_this_thread(priority: u8) {
    if priority > 0 {
        let cfg = RtConfig {
            sched_fifo_priority: priority,
            scheduler: Some(dct_rt::Scheduler::Fifo),
            mlockall: false,
            pin_cpu: false,
            ..RtConfig::default()
        };
        dct_rt::sched::apply_to_current_thread(&cfg);
    }
}

/// How a real-time run is made.
pub struct RealtimeOptions {
    pub out: PathBuf,
    /// Simulated seconds; `None`: the scenario's duration.
    pub duration_s: Option<f64>,
    /// Wall period = period × this, for bench and TCU.
    pub time_scale: Option<f64>,
    /// Every N-th tick goes to series.csv.
    pub series_every: usize,
    /// Cycle of the built-in TCU, ms (recorded in config.json).
    pub tcu_cycle_ms: f64,
    /// The live status line on stderr.
    pub live_status: bool,
    /// See [`unprivileged`].
    pub unprivileged: bool,
    /// Speeds, relative-motion and rattle-map plots.
    pub plots: bool,
    /// When a tick hangs past an abort (see [`dct_rt::hang_guard`]): `hung.json` is always
    /// written; with Some(code) the process then exits with it (the CLI: [`HUNG_EXIT_CODE`]),
    /// with None (tests, embedders) the run stays hung.
    pub hung_exit_code: Option<i32>,
    /// The run's one clock: the executive's deadlines, the hang guard, the bus's frame
    /// timestamps (the candump log) and the built-in TCU's time. Default: [`dct_rt::WallClock`]
    /// (UNIX time advanced monotonically, the epoch candump logs want).
    pub clock: Arc<dyn Clock>,
    /// `--tune`: the root whose settings are tuned for the run (`SysRoot::system()`; a
    /// fake tree in tests). None: nothing is changed.
    pub tune: Option<dct_rt::SysRoot>,
}

/// `dct-bench run`'s exit code when a tick never returned after an abort.
pub const HUNG_EXIT_CODE: i32 = 3;
/// Wall time a tick may go on past an abort before the run is declared hung (× time scale).
pub const HUNG_GRACE: Duration = Duration::from_secs(2);

impl Default for RealtimeOptions {
    fn default() -> Self {
        RealtimeOptions {
            out: PathBuf::from("runs/run"),
            duration_s: None,
            time_scale: None,
            series_every: 10,
            tcu_cycle_ms: 1.0,
            live_status: true,
            unprivileged: false,
            plots: true,
            hung_exit_code: None,
            clock: Arc::new(dct_rt::WallClock::new()),
            tune: None,
        }
    }
}

/// The resolved executive settings of a run.
pub fn rt_config_for(scenario: &Scenario, base: RtConfig, opts: &RealtimeOptions) -> RtConfig {
    let mut rt = base;
    rt.rate_hz = scenario.rate_hz as u32;
    if let Some(x) = opts.time_scale {
        rt.time_scale = x;
    }
    if opts.unprivileged {
        unprivileged(&mut rt);
    }
    rt.unpaced = false;
    rt
}

/// Runs `scenario` in real time with the bench side `make_bench` builds, the TCU at `tcu`,
/// `rt` as the executive's settings, and writes the run directory `opts.out`. Stops at the
/// end of the scenario, on `shared.request_stop()` (Ctrl-C) or a watchdog abort, and writes
/// every report in all three cases.
pub fn run<B, F>(
    scenario: &Scenario,
    rt: &RtConfig,
    opts: &RealtimeOptions,
    tcu: TcuPlacement,
    make_bench: F,
    shared: Arc<RtShared>,
) -> anyhow::Result<RealtimeRun>
where
    B: BenchSide,
    F: Fn(&Scenario) -> Result<B, String>,
{
    rt.validate().map_err(anyhow::Error::msg)?;
    // Before any thread starts: the TCU, link and writer threads inherit this mask and
    // stay off the sim thread's core (restored when the run returns).
    let off_sim_cpu = dct_rt::sched::keep_off_sim_cpu(rt);
    // `--tune`: machine settings for this run, put back when `tuning` is restored or dropped:
    // on every return below, and after Ctrl-C / SIGTERM (they end the loop, not the process).
    let mut tuning = tune_for_run(rt, opts)?;
    let machine_check = machine_check(rt, opts);
    let iface = tcu.interface();
    let (prepared, core) =
        setup::start_plant(scenario, rt, opts, iface, TcuClock::Wall, make_bench)?;
    let dir = prepared.dir.clone();
    let scenario = &prepared.recorded.scenario;
    let initial = *core.outputs();

    let (port, bus) = setup::start_bus(tcu, rt, &dir, opts.clock.clone())?;
    let (rec_tx, rec_rx) = crossbeam_channel::bounded(RECORD_QUEUE);
    let writer = start_wall_writer(&prepared, rec_rx, rt, core.mesh_equivalent_masses_kg())?;
    let live = Arc::new(LiveBench::default());
    let task = SimTask::new(
        core,
        port,
        rec_tx,
        prepared.setup.ticks,
        shared.clone(),
        live.clone(),
        StallWatch::for_reference_tcu()?,
    )
    .with_peer_stop(bus.tcu_stop.clone())
    .with_time_scale(rt.time_scale);
    spawn_hang_guard(&shared, rt, &dir, opts)?;
    let outcome = run_loop(task, rt, &shared, opts, scenario.tick_s(), &live);
    // Whatever happened, stop the TCU and the link so their threads end.
    bus.tcu_stop.store(true, Ordering::Release);
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            bus.abandon();
            return Err(anyhow::Error::msg(e).context("the real-time loop could not run"));
        }
    };
    let mut timing = outcome.report;
    restore_machine(&mut timing, tuning.as_mut(), off_sim_cpu);
    timing.machine_check = machine_check;
    let (summary, series) = gather(scenario, &timing, outcome.task, writer, bus, &initial)?;
    write_reports(&dir, scenario, &summary, &timing, series, opts.plots)?;
    Ok(RealtimeRun {
        dir,
        timing,
        summary,
    })
}

/// The writer thread of a wall-clock run: one priority below the bus threads (it must not
/// delay frames), napping between polls by the run's time scale.
fn start_wall_writer(
    prepared: &setup::PreparedRun,
    queue: crossbeam_channel::Receiver<Record>,
    rt: &RtConfig,
    equivalent_masses_kg: [f64; dct_model::driveline::MESH_COUNT],
) -> anyhow::Result<std::thread::JoinHandle<writer::WriterOutput>> {
    writer::start_writer_napping(
        &prepared.dir,
        &prepared.recorded.scenario,
        prepared.setup.series_every,
        queue,
        bus_priority(rt).saturating_sub(1),
        equivalent_masses_kg,
        writer::writer_poll(rt.time_scale),
    )
}

/// `--tune`: the machine tuned for a sim thread on the run's CPU (put back when restored or
/// dropped); None without `--tune`.
fn tune_for_run(
    rt: &RtConfig,
    opts: &RealtimeOptions,
) -> anyhow::Result<Option<dct_rt::tune::Tuning>> {
    opts.tune
        .as_ref()
        .map(|root| {
            dct_rt::tune::Tuning::apply(root, &dct_rt::tune::TuneRequest::for_run(rt))
                .map_err(anyhow::Error::msg)
        })
        .transpose()
}

/// Puts the machine back as the run found it (`--tune`'s changes, the other threads' CPU
/// mask) and records in `timing` what was changed and restored.
fn restore_machine(
    timing: &mut TimingReport,
    tuning: Option<&mut dct_rt::tune::Tuning>,
    off_sim_cpu: Option<dct_rt::sched::OffSimCpu>,
) {
    let mut tuned = tuning.map(|t| t.restore());
    timing.grants.other_threads_cpus = off_sim_cpu.as_ref().map(|g| g.cpus.clone());
    drop(off_sim_cpu);
    if let (Some(rec), Some(to)) = (tuned.as_mut(), &timing.grants.other_threads_cpus) {
        rec.changes.push(dct_rt::tune::threads_change(
            &dct_rt::sched::process_cpus(),
            to,
        ));
    }
    timing.tuning = tuned;
}

/// The cheap, non-measuring machine checks (one warning line when the machine is unfit);
/// none for an unprivileged run, which asks nothing of the machine.
fn machine_check(rt: &RtConfig, opts: &RealtimeOptions) -> Option<dct_rt::doctor::MachineCheck> {
    (!opts.unprivileged).then(|| {
        let root = opts.tune.clone().unwrap_or_else(dct_rt::SysRoot::system);
        let check = dct_rt::doctor::MachineCheck::run(&root, rt);
        if let Some(line) = check.warning_line() {
            eprintln!("{line}");
        }
        check
    })
}

/// After the loop: the writer's, the bus's and the bench side's reports gathered into the
/// run's summary; and the streamed series, still to be closed.
fn gather<B: BenchSide>(
    scenario: &Scenario,
    timing: &TimingReport,
    task: SimTask<B>,
    writer: std::thread::JoinHandle<writer::WriterOutput>,
    bus: setup::RunBus,
    initial: &dct_model::DriveLineOutputs,
) -> anyhow::Result<(RealtimeSummary, writer::StreamedSeries)> {
    let TaskEnd {
        core,
        records_dropped,
        tx_refused,
        stalls,
        rx_latency,
        plant_step_us,
    } = task.finish();
    let mut out = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    let journal_error = out.finish_journal(records_dropped);
    let (tcu_report, tcu_error, link_report) = bus.finish();
    let stalls =
        stalls.with_late_sends(&link_report.late_sends, link_report.late_sends_not_recorded);
    let bus_section = BusSection {
        link: link_report,
        bench: core.bench().bus_report(),
        tcu: tcu_report,
        tcu_error,
        tx_refused,
        rx_latency,
    };
    let journal = JournalSection {
        file: crate::journal::JOURNAL_FILE.into(),
        ticks: out.ticks,
        frames: out.frames,
        records_dropped,
        error: journal_error,
    };
    let mut summary = report::realtime_summary(
        scenario,
        timing,
        &mut out,
        initial,
        bus_section,
        core.bench().health().is_silent(),
        journal,
        stalls,
    );
    summary.plant_step_us = plant_step_us;
    Ok((summary, out.series))
}

/// Starts the hang guard: a tick that does not return [`HUNG_GRACE`] (× time scale) after
/// a watchdog abort is reported in `hung.json` (and exits when `exit_code` says so).
fn spawn_hang_guard(
    shared: &Arc<RtShared>,
    rt: &RtConfig,
    dir: &Path,
    opts: &RealtimeOptions,
) -> anyhow::Result<()> {
    let hung_file = dir.join("hung.json");
    let exit_code = opts.hung_exit_code;
    dct_rt::hang_guard::spawn(
        shared.clone(),
        opts.clock.clone(),
        HUNG_GRACE.mul_f64(rt.time_scale.max(1.0)),
        Duration::from_millis(100),
        move |h| report::report_hung(&hung_file, &h, exit_code),
    )
    .context("cannot start the hang guard thread")?;
    Ok(())
}

/// The executive's loop with the live status line on stderr (when `show`).
fn run_loop<B: BenchSide>(
    task: SimTask<B>,
    rt: &RtConfig,
    shared: &Arc<RtShared>,
    opts: &RealtimeOptions,
    dt_s: f64,
    live: &LiveBench,
) -> Result<dct_rt::RunOutcome<SimTask<B>>, dct_rt::RtError> {
    let tty = std::io::stderr().is_terminal();
    let show = opts.live_status;
    let clock = &opts.clock;
    let mut last_print_ns = clock.now_ns();
    dct_rt::run_with_status(
        task,
        clock.clone(),
        rt,
        shared.clone(),
        Duration::from_millis(250),
        |s: &LiveStatus| {
            if !show {
                return;
            }
            let finished = shared.loop_state() == dct_rt::LoopState::Finished;
            if tty {
                eprint!("\r{:<96}", report::status_line(s, dt_s, live));
                if finished {
                    eprintln!();
                }
            } else if finished || clock.now_ns().saturating_sub(last_print_ns) >= 5_000_000_000 {
                last_print_ns = clock.now_ns();
                eprintln!("{}", report::status_line(s, dt_s, live));
            }
        },
    )
}

/// series.csv gets its final name, and (when asked) the time plots: speeds, relative motion
/// (from the full-rate envelope the writer kept; the scalograms are left to `sim`). A
/// series the writer could not write is an error of the run, naming the cause.
pub(crate) fn write_series_and_plots(
    dir: &Path,
    scenario: &Scenario,
    summary: &RealtimeSummary,
    series: writer::StreamedSeries,
    with_plots: bool,
) -> anyhow::Result<()> {
    let writer::StreamedSeries { recorder, error } = series;
    if let Some(e) = error {
        anyhow::bail!(
            "series.csv: writing stopped midway ({e}); the rows so far are in {}",
            crate::series_csv::partial_path(&dir.join("series.csv")).display()
        );
    }
    let plots = recorder.close().context("series.csv")?;
    if with_plots {
        if let Err(e) = plots.write(scenario, &summary.run) {
            tracing::warn!("plots not written: {e:#}");
        }
    }
    Ok(())
}

/// summary.json, the timing reports, series.csv and (when asked) the plots.
fn write_reports(
    dir: &Path,
    scenario: &Scenario,
    summary: &RealtimeSummary,
    timing: &TimingReport,
    series: writer::StreamedSeries,
    with_plots: bool,
) -> anyhow::Result<()> {
    crate::rundir::write_json(&dir.join("summary.json"), summary).context("summary.json")?;
    timing
        .write_to_run_dir(dir)
        .map_err(anyhow::Error::msg)
        .context("timing.json / timing.txt")?;
    if let Err(e) = dct_report::timing_plot::timing_png(&dir.join(dct_rt::TIMING_PNG), timing) {
        tracing::warn!("timing.png not written: {e}");
    }
    write_series_and_plots(dir, scenario, summary, series, with_plots)
}

/// What a run hands back (everything is also in the run directory).
pub struct RealtimeRun {
    pub dir: PathBuf,
    pub timing: TimingReport,
    pub summary: RealtimeSummary,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_record_queue_holds_seconds_of_records_in_bounded_memory() {
        let bytes = RECORD_QUEUE * std::mem::size_of::<Record>();
        eprintln!(
            "record {} B, queue {} records = {:.1} MB",
            std::mem::size_of::<Record>(),
            RECORD_QUEUE,
            bytes as f64 / 1e6
        );
        const { assert!(RECORD_QUEUE >= 20_000, "at least 2 s at 10 kHz") };
        assert!(bytes <= 128 << 20, "{bytes} B preallocated (and locked)");
    }
}
