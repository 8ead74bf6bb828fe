//! Real-time runs (`dct-bench run`): the plant on the executive's sim thread, the TCU on a
//! bus (the built-in reference TCU on the in-process virtual bus, or a real one on
//! SocketCAN), a writer thread for the journal, the series and the summary statistics.
//!
//! Per tick the sim thread drains the rx queue into the plant's inputs, steps the plant,
//! queues the bench frames due, pushes the frames it applied and one tick record into a
//! bounded queue to the writer (never waiting: a full queue is counted), and tells the
//! watchdog whether the TCU has gone silent. Everything else happens elsewhere.

use crate::frames::{BenchState, BenchStatus};
use crate::journal::{digest_outputs, JournalWriter, JOURNAL_FILE};
use crate::lockstep::{PhaseTracker, Recording};
use crate::replay::{BenchSide, PlantCore, RecordedConfig, RunSetup, CONFIG_FILE};
use crate::summary::{EnergySummary, RunSummary};
use anyhow::Context;
use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError};

/// Nap of the writer thread between polls of the record queue.
const WRITER_POLL: std::time::Duration = std::time::Duration::from_millis(1);
use dct_can::{link, Bus, BusClock, LinkConfig, LinkReport, PeerHealth, SimPort, SystemClock};
use dct_model::driveline::{EnergyLedger, CL1, CL2, MESH_COUNT, MESH_NAMES};
use dct_model::rattle::{MeshStats, RattleThresholds};
use dct_model::{DriveLineInputs, DriveLineOutputs};
use dct_rt::{
    LiveStatus, MonotonicClock, Policy, PolicyActions, RtConfig, RtShared, StopReason, TickContext,
    TickOutcome, TickTask, TimingReport,
};
use dct_scenario::Scenario;
use dct_signals::Frame;
use dct_tcu::TcuOutputs;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// The candump -L log of both directions, in the run directory.
pub const CANDUMP_FILE: &str = "candump.log";
/// Records the sim thread may be ahead of the writer: 5 s at 10 kHz (~58 MB, allocated
/// and locked at start), so a writer delayed by a loaded machine catches up instead of
/// the journal losing ticks (a dropped record ends what replay can check).
pub const RECORD_QUEUE: usize = 50_000;
/// After the loop has caught up from a lag of at least [`CATCH_UP_LAG_US`], simulated µs
/// before a silent TCU is reported to the watchdog: while the bench catches up its simulated
/// time runs ahead of the TCU's clock, so the TCU's messages time out without the TCU being
/// at fault. 100 ms is past the longest TCU message timeout (`TCU_Status`, 3 x 20 ms), so
/// every message has had time to arrive again.
pub const SILENT_GRACE_AFTER_CATCH_UP_US: u64 = 100_000;
/// A lag (simulated µs) from which a catch-up can make the TCU look silent: a quarter of the
/// shortest TCU message timeout (`TCU_ClutchCmd`, 3 x 2 ms). Smaller misses cannot.
pub const CATCH_UP_LAG_US: f64 = 1500.0;

/// Holds a silent TCU back from the watchdog for [`SILENT_GRACE_AFTER_CATCH_UP_US`] after
/// each tick that started [`CATCH_UP_LAG_US`] or more late (see there why).
#[derive(Debug, Default, Clone, Copy)]
pub struct SilentAfterCatchUp {
    /// Simulated µs of the last such tick.
    last_catch_up_us: Option<u64>,
}

impl SilentAfterCatchUp {
    /// The flag to publish for the tick at simulated `now_us` that started `lag_us`
    /// (simulated µs) late, when the bus supervision says `peer_silent`.
    pub fn update(&mut self, now_us: u64, lag_us: f64, peer_silent: bool) -> bool {
        if lag_us >= CATCH_UP_LAG_US {
            self.last_catch_up_us = Some(now_us);
        }
        let settled = self
            .last_catch_up_us
            .is_none_or(|t| now_us.saturating_sub(t) >= SILENT_GRACE_AFTER_CATCH_UP_US);
        peer_silent && settled
    }
}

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
fn fifo_for_this_thread(priority: u8) {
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

/// One thing the sim thread tells the writer.
// The tick variant is large, but boxing it would allocate on the sim thread every tick.
#[allow(clippy::large_enum_variant)]
pub enum Record {
    /// A TCU frame applied at `tick`.
    Frame {
        tick: u64,
        frame: Frame,
    },
    /// The safe state entered at `tick`.
    SafeState {
        tick: u64,
    },
    Tick(TickRecord),
}

/// What one tick produced.
#[derive(Clone, Copy)]
pub struct TickRecord {
    pub tick: u64,
    pub outputs: DriveLineOutputs,
    /// The TCU's status as the bench last received it (with the commands in force).
    pub tcu: TcuOutputs,
    pub inputs: DriveLineInputs,
}

/// What the status line shows besides the loop's own figures.
#[derive(Debug, Default)]
pub struct LiveBench {
    pub gear: AtomicU8,
    pub safe_state: AtomicBool,
}

/// The sim thread's task.
pub struct SimTask<B: BenchSide> {
    core: PlantCore<B>,
    port: SimPort,
    records: Option<Sender<Record>>,
    records_dropped: u64,
    tx_refused: u64,
    ticks: u64,
    shared: Arc<RtShared>,
    health: Arc<PeerHealth>,
    live: Arc<LiveBench>,
    silent_hold: SilentAfterCatchUp,
    /// Wall ns per simulated ns.
    time_scale: f64,
    /// Set in the last tick: the built-in TCU stops before it could see the bench go quiet.
    peer_stop: Option<Arc<AtomicBool>>,
}

impl<B: BenchSide> SimTask<B> {
    pub fn new(
        core: PlantCore<B>,
        port: SimPort,
        records: Sender<Record>,
        ticks: u64,
        shared: Arc<RtShared>,
        live: Arc<LiveBench>,
    ) -> Self {
        let health = core.bench().health();
        SimTask {
            core,
            port,
            records: Some(records),
            records_dropped: 0,
            tx_refused: 0,
            ticks,
            shared,
            health,
            live,
            silent_hold: SilentAfterCatchUp::default(),
            time_scale: 1.0,
            peer_stop: None,
        }
    }

    /// The run's time scale (wall / simulated), to judge its lags in simulated time.
    pub fn with_time_scale(mut self, time_scale: f64) -> Self {
        self.time_scale = time_scale;
        self
    }

    /// A flag to set when the run ends (stops the built-in TCU in step with the bench).
    pub fn with_peer_stop(mut self, stop: Arc<AtomicBool>) -> Self {
        self.peer_stop = Some(stop);
        self
    }

    fn push(&mut self, r: Record) {
        if let Some(q) = &self.records {
            match q.try_send(r) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.records_dropped += 1
                }
            }
        }
    }

    /// Closes the record queue (the writer then finishes) and gives back the parts.
    pub fn finish(mut self) -> (PlantCore<B>, u64, u64) {
        self.records = None;
        (self.core, self.records_dropped, self.tx_refused)
    }
}

impl<B: BenchSide> TickTask for SimTask<B> {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        let k = ctx.tick;
        while let Some(rx) = self.port.try_recv() {
            self.core.apply(k, &rx.frame);
            self.push(Record::Frame {
                tick: k,
                frame: rx.frame,
            });
        }
        if ctx.safe_state && !self.core.safe_state() {
            self.core.enter_safe_state();
            self.live.safe_state.store(true, Ordering::Relaxed);
            self.push(Record::SafeState { tick: k });
        }
        let step = self.core.step(k);
        let state = BenchStatus {
            sim_time_s: ctx.sim_time_s(),
            deadline_misses: self.shared.status().deadline_misses,
            state: if ctx.safe_state {
                BenchState::SafeState
            } else {
                BenchState::Running
            },
        };
        let port = &self.port;
        let mut refused = 0;
        self.core.transmit(k, &step.driver, &state, &mut |f| {
            if !port.try_send(f) {
                refused += 1;
            }
        });
        self.tx_refused += refused;
        let tcu = step.commands.tcu_outputs();
        let record = TickRecord {
            tick: k,
            outputs: *self.core.outputs(),
            tcu,
            inputs: step.inputs,
        };
        self.push(Record::Tick(record));
        let now_us = ctx.sim_time_ns / 1000;
        let lag_us = ctx.lag_ns as f64 / self.time_scale / 1e3;
        let silent = self
            .silent_hold
            .update(now_us, lag_us, self.health.is_silent());
        self.shared.set_tcu_silent(silent);
        self.live.gear.store(tcu.current_gear, Ordering::Relaxed);
        let last = k + 1 >= self.ticks;
        if last || self.shared.stop_requested() {
            if let Some(stop) = &self.peer_stop {
                stop.store(true, Ordering::Release);
            }
        }
        if last {
            TickOutcome::Finish
        } else {
            TickOutcome::Continue
        }
    }

    fn enter_safe_state(&mut self) {
        // Takes effect in the tick that follows (`ctx.safe_state`), where it is journaled.
    }

    fn queue_overflows(&self) -> u64 {
        self.records_dropped + self.tx_refused
    }
}

/// What the writer thread gathered.
pub struct WriterOutput {
    pub recording: Recording,
    pub ticks: u64,
    pub frames: u64,
    pub safe_state_tick: Option<u64>,
    pub phases: Vec<crate::summary::PhaseRecord>,
    pub shifts: Vec<crate::summary::ShiftRecord>,
    pub meshes: BTreeMap<String, dct_model::rattle::MeshSummary>,
    pub last_outputs: Option<DriveLineOutputs>,
    pub last_tcu: TcuOutputs,
    /// Times the TCU's status went from no fault flag to some (verdict facts).
    pub tcu_fault_reports: u64,
    /// The first error writing the journal (the run went on).
    pub journal_error: Option<String>,
    journal: Option<JournalWriter<BufWriter<File>>>,
}

impl WriterOutput {
    /// Writes the journal's end line.
    pub fn finish_journal(&mut self, dropped: u64) -> Option<String> {
        if let Some(j) = self.journal.take() {
            if let Err(e) = j.finish(self.ticks, dropped) {
                self.journal_error.get_or_insert(e.to_string());
            }
        }
        self.journal_error.clone()
    }
}

/// The writer thread's state.
struct Writer {
    journal: Option<JournalWriter<BufWriter<File>>>,
    journal_error: Option<String>,
    rec: Recording,
    every: u64,
    tracker: PhaseTracker,
    whole: [MeshStats; MESH_COUNT],
    dt_s: f64,
    ticks: u64,
    frames: u64,
    safe_state_tick: Option<u64>,
    last_outputs: Option<DriveLineOutputs>,
    last_tcu: TcuOutputs,
    tcu_fault_reports: u64,
}

impl Writer {
    fn journal_io(&mut self, r: std::io::Result<()>) {
        if let Err(e) = r {
            self.journal_error.get_or_insert(e.to_string());
        }
    }

    fn handle(&mut self, r: Record) {
        match r {
            Record::Frame { tick, frame } => {
                self.frames += 1;
                if let Some(j) = self.journal.as_mut() {
                    let res = j.frame(tick, &frame);
                    self.journal_io(res);
                }
            }
            Record::SafeState { tick } => {
                self.safe_state_tick = Some(tick);
                if let Some(j) = self.journal.as_mut() {
                    let res = j.safe_state(tick);
                    self.journal_io(res);
                }
            }
            Record::Tick(t) => {
                if let Some(j) = self.journal.as_mut() {
                    // A dropped record leaves a hole: the journal says so in its end line.
                    if j.next_tick() == t.tick {
                        if let Err(e) = j.digest(t.tick, digest_outputs(&t.outputs)) {
                            self.journal_error.get_or_insert(e.to_string());
                        }
                    } else if self.journal_error.is_none() {
                        self.journal_error = Some(format!(
                            "tick records missing from tick {} (queue full); digests stop there",
                            j.next_tick()
                        ));
                    }
                }
                let time = t.tick as f64 * self.dt_s;
                self.tracker.tick(time, self.dt_s, &t.tcu, &t.outputs);
                for (i, s) in self.whole.iter_mut().enumerate() {
                    s.add(&t.outputs.mesh[i]);
                }
                if t.tick % self.every == 0 {
                    self.rec.push(&t.outputs, &t.tcu);
                }
                self.ticks = t.tick + 1;
                if t.tcu.faults != 0 && self.last_tcu.faults == 0 {
                    self.tcu_fault_reports += 1;
                }
                self.last_outputs = Some(t.outputs);
                self.last_tcu = t.tcu;
            }
        }
    }

    fn run(mut self, queue: Receiver<Record>) -> WriterOutput {
        // Poll, never park in recv: a parked receiver turns the sim thread's next try_send into
        // a futex wake-up (10-15 us in a VM) on nearly every tick. The queue holds far more
        // than 1 ms of records, so a 1 ms nap never fills it.
        loop {
            match queue.try_recv() {
                Ok(r) => self.handle(r),
                Err(TryRecvError::Empty) => std::thread::sleep(WRITER_POLL),
                Err(TryRecvError::Disconnected) => break,
            }
        }
        let end = self.ticks as f64 * self.dt_s;
        let (phases, shifts) = self.tracker.finish(end);
        let meshes = self
            .whole
            .iter()
            .enumerate()
            .map(|(i, s)| (MESH_NAMES[i].to_string(), s.summary(end)))
            .collect();
        WriterOutput {
            recording: self.rec,
            ticks: self.ticks,
            frames: self.frames,
            safe_state_tick: self.safe_state_tick,
            phases,
            shifts,
            meshes,
            last_outputs: self.last_outputs,
            last_tcu: self.last_tcu,
            tcu_fault_reports: self.tcu_fault_reports,
            journal_error: self.journal_error,
            journal: self.journal,
        }
    }
}

/// Starts the writer thread.
fn start_writer(
    dir: &Path,
    scenario: &Scenario,
    initial: &DriveLineOutputs,
    series_every: usize,
    queue: Receiver<Record>,
    priority: u8,
    equivalent_mass_kg: [f64; MESH_COUNT],
) -> anyhow::Result<JoinHandle<WriterOutput>> {
    let path = dir.join(JOURNAL_FILE);
    let file = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
    let journal = JournalWriter::new(BufWriter::with_capacity(1 << 20, file))
        .with_context(|| format!("cannot write {}", path.display()))?;
    let thresholds: RattleThresholds = scenario.rattle;
    let writer = Writer {
        journal: Some(journal),
        journal_error: None,
        rec: Recording::default(),
        every: series_every.max(1) as u64,
        tracker: PhaseTracker::new(
            thresholds,
            [initial.speed_rad_s[CL1], initial.speed_rad_s[CL2]],
            scenario.tick_s(),
            equivalent_mass_kg,
        ),
        whole: [MeshStats::default(); MESH_COUNT],
        dt_s: scenario.tick_s(),
        ticks: 0,
        frames: 0,
        safe_state_tick: None,
        last_outputs: None,
        last_tcu: TcuOutputs::default(),
        tcu_fault_reports: 0,
    };
    std::thread::Builder::new()
        .name("dct-writer".into())
        .spawn(move || {
            // Below the bus threads, above ordinary load: a compiler on the other core
            // must not starve the journal (it sleeps 1 ms whenever the queue is empty).
            fifo_for_this_thread(priority);
            writer.run(queue)
        })
        .context("cannot start the writer thread")
}

/// A TCU node beside the bench (the built-in TCU, or a test's): runs on its own node of the
/// virtual bus until `stop`, with the bench's time scale, and reports for the summary.
pub type TcuNode =
    Box<dyn FnOnce(Arc<dyn Bus>, f64, Arc<AtomicBool>) -> anyhow::Result<serde_json::Value> + Send>;

/// Where the TCU is.
pub enum TcuPlacement {
    /// A node on the in-process virtual bus, in its own thread.
    Virtual(TcuNode),
    /// On a CAN interface (SocketCAN): the bench only opens it.
    Interface(String),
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
            tune: None,
        }
    }
}

/// The `bus` section of summary.json.
#[derive(Serialize)]
pub struct BusSection {
    pub link: LinkReport,
    /// The bench side's receive supervision and transmit counts.
    pub bench: serde_json::Value,
    /// The built-in TCU's own report, when it ran here.
    pub tcu: Option<serde_json::Value>,
    /// Frames the sim thread could not queue for sending.
    pub tx_refused: u64,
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
}

/// What a run hands back (everything is also in the run directory).
pub struct RealtimeRun {
    pub dir: PathBuf,
    pub timing: TimingReport,
    pub summary: RealtimeSummary,
}

fn status_line(s: &LiveStatus, dt_s: f64, live: &LiveBench) -> String {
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

/// A tick never returned after an abort: say so on stderr and in `hung.json` (the other
/// reports need the loop's end and cannot be written), then exit when asked to.
fn report_hung(path: &Path, h: &dct_rt::hang_guard::Hung, exit_code: Option<i32>) {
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
    let mut tuning = match &opts.tune {
        Some(root) => Some(
            dct_rt::tune::Tuning::apply(root, dct_rt::doctor::candidate_cpu(rt))
                .map_err(anyhow::Error::msg)?,
        ),
        None => None,
    };
    let machine_check = (!opts.unprivileged).then(|| {
        let root = opts.tune.clone().unwrap_or_else(dct_rt::SysRoot::system);
        let check = dct_rt::doctor::MachineCheck::run(&root, rt);
        if let Some(line) = check.warning_line() {
            eprintln!("{line}");
        }
        check
    });
    let dir = opts.out.clone();
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create run directory {}", dir.display()))?;
    let duration_s = opts.duration_s.unwrap_or(scenario.duration_s);
    if !(duration_s.is_finite() && duration_s > 0.0) {
        anyhow::bail!("--duration-s must be a positive number of seconds, got {duration_s}");
    }
    let ticks = (duration_s * scenario.rate_hz).round().max(1.0) as u64;
    let (iface, builtin) = match &tcu {
        TcuPlacement::Virtual(_) => (None, true),
        TcuPlacement::Interface(i) => (Some(i.clone()), false),
    };
    let setup = RunSetup {
        ticks,
        iface,
        builtin_tcu: builtin,
        tcu_cycle_ms: opts.tcu_cycle_ms,
        series_every: opts.series_every.max(1),
        bench_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    // The run uses the config as replay will read it back: the same bits on both sides.
    let json = RecordedConfig::to_json(scenario, rt, &setup).map_err(anyhow::Error::msg)?;
    let recorded = RecordedConfig::from_json(&json)
        .map_err(|e| anyhow::anyhow!("the run config does not read back: {e}"))?;
    std::fs::write(dir.join(CONFIG_FILE), &json)
        .with_context(|| format!("cannot write {}", dir.join(CONFIG_FILE).display()))?;
    let scenario = &recorded.scenario;

    let bench = make_bench(scenario).map_err(anyhow::Error::msg)?;
    let core = PlantCore::new(scenario, bench).map_err(anyhow::Error::msg)?;
    let initial = *core.outputs();
    let start_energy: EnergyLedger = initial.energy;

    // The bus: the TCU's node and the bench's link threads (with the candump log).
    let codec = Arc::new(dct_signals::Codec::embedded().context("the embedded DBC")?);
    let clock: Arc<dyn BusClock> = Arc::new(SystemClock::new());
    let tcu_stop = Arc::new(AtomicBool::new(false));
    let (bench_bus, tcu_thread): (Arc<dyn Bus>, Option<JoinHandle<_>>) = match tcu {
        TcuPlacement::Virtual(node) => {
            let vbus = dct_can::VirtualBus::with_clock("vbus0", clock.clone());
            let tcu_bus: Arc<dyn Bus> =
                Arc::new(vbus.node(dct_can::virtual_bus::DEFAULT_NODE_BUFFER));
            let bench_bus: Arc<dyn Bus> =
                Arc::new(vbus.node(dct_can::virtual_bus::DEFAULT_NODE_BUFFER));
            let stop = tcu_stop.clone();
            let scale = rt.time_scale;
            let prio = bus_priority(rt);
            let t = std::thread::Builder::new()
                .name("dct-tcu".into())
                .spawn(move || {
                    // The TCU stands for hardware of its own: schedule it (and the link
                    // threads it starts, which inherit this) ahead of ordinary load.
                    fifo_for_this_thread(prio);
                    node(tcu_bus, scale, stop)
                })
                .context("cannot start the TCU thread")?;
            (bench_bus, Some(t))
        }
        TcuPlacement::Interface(iface) => {
            let bus = dct_can::SocketCanBus::open(&iface)
                .with_context(|| format!("cannot open CAN interface {iface}"))?;
            (Arc::new(bus), None)
        }
    };
    let log_path = dir.join(CANDUMP_FILE);
    let log =
        File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
    // Started from a short-lived thread at the bus priority, which the link threads inherit.
    let prio = bus_priority(rt);
    let (port, link_handle) = std::thread::scope(|s| {
        s.spawn(|| {
            fifo_for_this_thread(prio);
            link::start(
                bench_bus,
                codec,
                clock,
                &LinkConfig::default(),
                Some(Box::new(BufWriter::new(log))),
            )
        })
        .join()
        .map_err(|_| std::io::Error::other("the link starter thread panicked"))?
    })
    .context("cannot start the bench's CAN link threads")?;

    let (rec_tx, rec_rx) = crossbeam_channel::bounded(RECORD_QUEUE);
    let writer = start_writer(
        &dir,
        scenario,
        &initial,
        setup.series_every,
        rec_rx,
        bus_priority(rt).saturating_sub(1),
        core.mesh_equivalent_masses_kg(),
    )?;
    let live = Arc::new(LiveBench::default());
    let task = SimTask::new(core, port, rec_tx, ticks, shared.clone(), live.clone())
        .with_peer_stop(tcu_stop.clone())
        .with_time_scale(rt.time_scale);

    let hung_file = dir.join("hung.json");
    let hung_exit = opts.hung_exit_code;
    dct_rt::hang_guard::spawn(
        shared.clone(),
        MonotonicClock::new(),
        HUNG_GRACE.mul_f64(rt.time_scale.max(1.0)),
        Duration::from_millis(100),
        move |h| report_hung(&hung_file, &h, hung_exit),
    )
    .context("cannot start the hang guard thread")?;

    let dt_s = scenario.tick_s();
    let tty = std::io::stderr().is_terminal();
    let mut last_print = std::time::Instant::now();
    let show = opts.live_status;
    let outcome = dct_rt::run_with_status(
        task,
        MonotonicClock::new(),
        rt,
        shared.clone(),
        Duration::from_millis(250),
        |s: &LiveStatus| {
            if !show {
                return;
            }
            let finished = shared.loop_state() == dct_rt::LoopState::Finished;
            if tty {
                eprint!("\r{:<96}", status_line(s, dt_s, &live));
                if finished {
                    eprintln!();
                }
            } else if finished || last_print.elapsed() >= Duration::from_secs(5) {
                last_print = std::time::Instant::now();
                eprintln!("{}", status_line(s, dt_s, &live));
            }
        },
    );
    // Whatever happened, stop the TCU and the link so their threads end.
    tcu_stop.store(true, Ordering::Release);
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            let _ = link_handle.stop();
            if let Some(t) = tcu_thread {
                let _ = t.join();
            }
            return Err(anyhow::Error::msg(e).context("the real-time loop could not run"));
        }
    };
    let mut timing = outcome.report;
    let mut tuned = tuning.as_mut().map(|t| t.restore());
    timing.grants.other_threads_cpus = off_sim_cpu.as_ref().map(|g| g.cpus.clone());
    drop(off_sim_cpu);
    if let (Some(rec), Some(to)) = (tuned.as_mut(), &timing.grants.other_threads_cpus) {
        rec.changes.push(dct_rt::tune::threads_change(
            &dct_rt::sched::process_cpus(),
            to,
        ));
    }
    timing.tuning = tuned;
    timing.machine_check = machine_check;
    let (core, records_dropped, tx_refused) = outcome.task.finish();
    let mut out = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the writer thread panicked"))?;
    let journal_error = out.finish_journal(records_dropped);
    let tcu_report = match tcu_thread {
        Some(t) => match t.join() {
            Ok(Ok(v)) => Some(v),
            Ok(Err(e)) => Some(serde_json::Value::String(format!("TCU node failed: {e:#}"))),
            Err(_) => Some(serde_json::Value::String("TCU thread panicked".into())),
        },
        None => None,
    };
    let link_report = link_handle.stop();

    let end_s = out.ticks as f64 * dt_s;
    let final_out = out.last_outputs.unwrap_or(initial);
    let run_summary = RunSummary {
        scenario: scenario.name.clone(),
        duration_s: end_s,
        wall_s: timing.wall_duration_s,
        rate_hz: scenario.rate_hz,
        meshes: std::mem::take(&mut out.meshes),
        phases: std::mem::take(&mut out.phases),
        shifts: std::mem::take(&mut out.shifts),
        final_gear: out.last_tcu.current_gear,
        final_vehicle_speed_km_h: final_out.vehicle_speed_m_s * 3.6,
        energy: EnergySummary::between(&start_energy, &final_out.energy),
        stats_window_s: None,
    };
    let summary = RealtimeSummary {
        run: run_summary,
        time_scale: rt.time_scale,
        bus: BusSection {
            link: link_report,
            bench: core.bench().bus_report(),
            tcu: tcu_report,
            tx_refused,
        },
        watchdog: WatchdogSection {
            stop_reason: timing.stop_reason,
            deadline_misses: timing.deadline_misses,
            max_consecutive_misses: timing.max_consecutive_misses,
            safe_state_tick: out.safe_state_tick,
            tcu_silent_at_end: core.bench().health().is_silent(),
            policy_actions: timing.policy_actions.clone(),
        },
        journal: JournalSection {
            file: JOURNAL_FILE.into(),
            ticks: out.ticks,
            frames: out.frames,
            records_dropped,
            error: journal_error,
        },
        tcu_fault_reports: out.tcu_fault_reports,
    };
    crate::rundir::write_json(&dir.join("summary.json"), &summary).context("summary.json")?;
    timing
        .write_to_run_dir(&dir)
        .map_err(anyhow::Error::msg)
        .context("timing.json / timing.txt")?;
    if let Err(e) = dct_report::timing_plot::timing_png(&dir.join(dct_rt::TIMING_PNG), &timing) {
        tracing::warn!("timing.png not written: {e}");
    }
    crate::rundir::write_series_csv(&dir.join("series.csv"), &out.recording, 1)
        .context("series.csv")?;
    if opts.plots {
        if let Err(e) = plots(&dir, scenario, &summary.run, &out.recording) {
            tracing::warn!("plots not written: {e:#}");
        }
    }
    Ok(RealtimeRun {
        dir,
        timing,
        summary,
    })
}

/// The cheap plots of a real-time run, from the (decimated) series: speeds, relative motion,
/// rattle map. The scalograms need the full-rate series and are left to `sim`.
fn plots(dir: &Path, scenario: &Scenario, s: &RunSummary, r: &Recording) -> anyhow::Result<()> {
    crate::plots::time_plots(dir, scenario, s, r)
}

/// The built-in TCU: the reference TCU behind its frames ([`dct_tcu::can_tcu::CanTcu`]) with
/// the scenario's calibration, stepping every `cycle_ms` of TCU time on its own thread.
pub fn builtin_tcu(scenario: &Scenario, cycle_ms: f64) -> anyhow::Result<TcuNode> {
    builtin_tcu_silent_from(scenario, cycle_ms, None)
}

/// [`builtin_tcu`], falling silent (every frame it sends dropped) from `silent_from_s` of TCU
/// time on: the scenario's `[faults] tcu_silent_from_s`.
pub fn builtin_tcu_silent_from(
    scenario: &Scenario,
    cycle_ms: f64,
    silent_from_s: Option<f64>,
) -> anyhow::Result<TcuNode> {
    use dct_tcu::can_tcu::node::{run_node, NodeOptions};
    use dct_tcu::can_tcu::{silent_from, CanTcu, CanTcuConfig};
    let dct_scenario::PlantSpec::DriveLine { tcu, .. } = &scenario.plant else {
        anyhow::bail!("{}: not a driveline scenario", scenario.name);
    };
    if !(cycle_ms.is_finite() && cycle_ms > 0.0) {
        anyhow::bail!("--tcu-cycle-ms must be positive, got {cycle_ms}");
    }
    let codec = Arc::new(dct_signals::Codec::embedded().context("the embedded DBC")?);
    let cfg = CanTcuConfig {
        cycle_us: (cycle_ms * 1000.0).round() as u64,
        faults: silent_from_s
            .map(|t| silent_from(&codec, t))
            .unwrap_or_default(),
        ..CanTcuConfig::default()
    };
    let can_tcu = CanTcu::new(codec, (**tcu).clone(), cfg).context("the built-in TCU")?;
    Ok(Box::new(move |bus, time_scale, stop| {
        let opts = NodeOptions {
            time_scale,
            duration_s: None,
            link: LinkConfig::default(),
        };
        let report = run_node(bus, can_tcu, &opts, None, &stop)?;
        Ok(serde_json::to_value(report)?)
    }))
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

    #[test]
    fn a_silent_tcu_is_held_back_for_the_grace_after_a_catch_up_only() {
        let mut hold = SilentAfterCatchUp::default();
        // No catch-up yet: a silent TCU is reported at once, a talking one never.
        assert!(hold.update(1_000, 0.0, true));
        assert!(!hold.update(1_100, 0.0, false));
        // A lag just under the threshold changes nothing.
        assert!(hold.update(1_200, CATCH_UP_LAG_US - 1.0, true));
        // A tick 2 ms late at t = 10 ms: the TCU looks silent only because the bench ran
        // ahead of it; held back until the grace has passed...
        let t0 = 10_000;
        assert!(!hold.update(t0, 2_000.0, true));
        assert!(!hold.update(t0 + SILENT_GRACE_AFTER_CATCH_UP_US - 100, 0.0, true));
        // ...then reported again.
        assert!(hold.update(t0 + SILENT_GRACE_AFTER_CATCH_UP_US, 0.0, true));
        // Each new catch-up restarts the grace.
        let t1 = t0 + 2 * SILENT_GRACE_AFTER_CATCH_UP_US;
        assert!(!hold.update(t1, CATCH_UP_LAG_US, true));
        assert!(!hold.update(t1 + SILENT_GRACE_AFTER_CATCH_UP_US / 2, 0.0, true));
        assert!(hold.update(t1 + SILENT_GRACE_AFTER_CATCH_UP_US, 0.0, true));
    }
}
