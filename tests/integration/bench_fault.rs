//! A stall of the bench, injected on a hand-driven clock (no real sleeping): the real sim
//! task (plant, bench frames, link) on the executive's tick loop, one tick made to take
//! as long as the test says. A lag just under what the TCU's fastest timeout tolerates
//! (4 ms: 6 ms timeout less the 2 ms cycle of `BENCH_ClutchFb`) keeps the TCU's verdicts;
//! one just over makes them INVALID and the run a bench fault. The bench's own deadline
//! criterion is judged either way. Frames the link holds past that tolerance, with every
//! tick on time, are a bench fault too. On the same clock: the sim task tells its link when
//! the next bench frames come.

use dct_bench::frames::BenchFrames;
use dct_bench::plant_core::PlantCore;
use dct_bench::realtime::{LiveBench, Record, SimTask, StallLog, StallWatch, TaskEnd};
use dct_bench::replay::bench_frames_for;
use dct_bench::verdicts;
use dct_can::{Bus, BusError, LinkConfig, LinkHandle, RxFrame, TxSchedule, VirtualBus};
use dct_rt::{ManualClock, RtConfig, RtShared, TickContext, TickLoop, TickOutcome, TickTask};
use dct_scenario::{
    judge_all, BenchFault, BenchFaultSource, CriterionKind, CriterionSpec, Judges, Outcome,
    RunFacts, Scenario, ScenarioOutcome,
};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

const TICKS: u64 = 2_000;
const PERIOD_NS: u64 = 100_000;

/// The sim task, with tick `at` taking `cost_ns` of the hand-driven clock.
struct Stalling<T> {
    inner: T,
    clock: ManualClock,
    at: u64,
    cost_ns: u64,
}

impl<T: TickTask> TickTask for Stalling<T> {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        let o = self.inner.tick(ctx);
        if ctx.tick == self.at {
            self.clock.advance_ns(self.cost_ns);
        }
        o
    }
    fn enter_safe_state(&mut self) {
        self.inner.enter_safe_state()
    }
}

/// The real sim task (runup_a's plant, the bench frames, a link on a virtual bus) on the
/// hand-driven `clock`, at `time_scale` wall s per simulated s, sharing `shared` with the
/// tick loop that will run it.
fn sim_task(
    clock: &ManualClock,
    time_scale: f64,
    shared: Arc<RtShared>,
) -> (SimTask<BenchFrames>, LinkHandle) {
    let bus = VirtualBus::with_clock("vbench", Arc::new(clock.clone()));
    let node = Arc::new(bus.node(4096));
    sim_task_on(clock, time_scale, shared, node, LinkConfig::default())
}

/// [`sim_task`] with its link on `bus`, set up by `link_config`.
fn sim_task_on(
    clock: &ManualClock,
    time_scale: f64,
    shared: Arc<RtShared>,
    bus: Arc<dyn Bus>,
    link_config: LinkConfig,
) -> (SimTask<BenchFrames>, LinkHandle) {
    let scenario = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml"),
    )
    .expect("runup_a");
    let core = PlantCore::new(
        &scenario,
        bench_frames_for(&scenario).expect("bench frames"),
    )
    .expect("plant");
    let codec = Arc::new(dct_signals::Codec::embedded().expect("embedded DBC"));
    let (port, link) =
        dct_can::link::start(bus, codec, Arc::new(clock.clone()), &link_config, None)
            .expect("link");
    // The records are dropped unread: the queue holds the whole run.
    let (rec_tx, _rec_rx) = crossbeam_channel::bounded::<Record>(TICKS as usize * 4);
    let task = SimTask::new(
        core,
        port,
        rec_tx,
        TICKS,
        shared,
        Arc::new(LiveBench::default()),
        StallWatch::for_reference_tcu().expect("TCU timeouts"),
    )
    .with_time_scale(time_scale);
    (task, link)
}

/// Runs `task` for [`TICKS`] ticks at 10 kHz on `clock`; `shared` is the one its sim task has.
fn run(task: &mut impl TickTask, clock: ManualClock, time_scale: f64, shared: Arc<RtShared>) {
    let cfg = RtConfig {
        rate_hz: 10_000,
        max_ticks: Some(TICKS),
        time_scale,
        ..RtConfig::default()
    };
    let mut lp = TickLoop::new(&cfg, clock, shared).expect("tick loop");
    lp.run(task);
}

/// Runs the first 0.2 s of runup_a with tick 1000 ending `lag_us` past the next release
/// (so tick 1001 starts `lag_us` late); returns the bench's stall log.
fn run_with_lag(lag_us: u64) -> StallLog {
    let clock = ManualClock::new(0);
    let shared = RtShared::new();
    let (task, link) = sim_task(&clock, 1.0, shared.clone());
    let mut stalling = Stalling {
        inner: task,
        clock: clock.clone(),
        at: 1_000,
        cost_ns: lag_us * 1000 + PERIOD_NS,
    };
    run(&mut stalling, clock, 1.0, shared);
    let TaskEnd { stalls, .. } = stalling.inner.finish();
    link.stop();
    stalls
}

fn criteria() -> Vec<CriterionSpec> {
    let spec = CriterionSpec::with_limit;
    vec![
        spec(CriterionKind::MaxE2eErrors, 0.0),
        spec(CriterionKind::MinGearReached, 1.0),
        spec(CriterionKind::MaxDeadlineMisses, 1000.0),
    ]
}

fn facts(stalls: &StallLog) -> RunFacts {
    RunFacts {
        max_gear: 1,
        bus: true,
        bench_faults: stalls.episodes.clone(),
        ..RunFacts::default()
    }
}

#[test]
fn a_stall_just_under_the_tcu_timeout_keeps_the_verdicts() {
    let stalls = run_with_lag(3_990);
    assert_eq!(stalls.tolerated_lag_ms, Some(4.0));
    assert!((stalls.max_lag_ms - 3.99).abs() < 1e-9, "{stalls:?}");
    verdicts_pass(&stalls);
}

/// Judges the run of `faults`: no bench fault, every verdict PASS, and the closing line
/// says so.
fn verdicts_pass(faults: &StallLog) {
    assert!(faults.episodes.is_empty(), "{faults:?}");
    let f = facts(faults);
    let v = judge_all(&criteria(), &f);
    assert!(v.iter().all(|v| v.outcome == Outcome::Pass), "{v:?}");
    assert_eq!(ScenarioOutcome::of(&v), ScenarioOutcome::Pass);
    assert_eq!(verdicts::closing_line(&f, &v, 10_000.0, None), "PASS");
}

#[test]
fn a_stall_just_over_the_tcu_timeout_invalidates_the_tcu_verdicts() {
    let stalls = run_with_lag(4_010);
    let e = the_one_fault(&stalls, BenchFaultSource::Tick);
    // Tick 1001 (0.1001 s) started 4.01 ms late; the catch-up ticks after it start 100 µs
    // less late each (they cost nothing on this clock), so one tick was over 4 ms.
    assert!((e.start_s - 0.1001).abs() < 1e-9, "{e:?}");
    assert!((e.max_lag_ms - 4.01).abs() < 1e-9, "{e:?}");
    assert_eq!(e.timeouts_crossed, vec!["BENCH_ClutchFb 6 ms".to_string()]);
    let line = tcu_verdicts_are_invalid(&stalls);
    assert!(
        line.starts_with("this machine could not hold 10 kHz (longest stall 4.0 ms"),
        "{line}"
    );
}

/// The one bench fault of `faults`, of `source`.
fn the_one_fault(faults: &StallLog, source: BenchFaultSource) -> &BenchFault {
    assert_eq!(faults.episodes.len(), 1, "{faults:?}");
    let e = &faults.episodes[0];
    assert_eq!(e.source, source, "{e:?}");
    e
}

/// Judges the run of `faults`: every TCU criterion INVALID, the bench's own PASS, the run
/// a bench fault and its closing line no PASS; returns that line.
fn tcu_verdicts_are_invalid(faults: &StallLog) -> String {
    let f = facts(faults);
    let v = judge_all(&criteria(), &f);
    for v in &v {
        let want = match v.judges {
            Judges::Tcu => Outcome::Invalid,
            Judges::Bench => Outcome::Pass,
        };
        assert_eq!(v.outcome, want, "{v:?}");
    }
    assert_eq!(ScenarioOutcome::of(&v), ScenarioOutcome::BenchFault);
    let line = verdicts::closing_line(&f, &v, 10_000.0, None);
    assert!(!line.contains("PASS"), "{line}");
    line
}

/// The sim task tells its link when the next bench frames come, in wall time: the release
/// of the tick they are due in (the link's tx thread sleeps until then). Checked after
/// every tick against the DBC's cycle times, at time scale 1 and 3.
#[test]
fn the_sim_task_announces_the_release_of_the_next_tick_with_bench_frames() {
    struct Announcements<T> {
        inner: T,
        link: LinkHandle,
        seen: Vec<(u64, u64, Option<u64>)>,
    }
    impl<T: TickTask> TickTask for Announcements<T> {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            let o = self.inner.tick(ctx);
            let announced = self.link.announced_next_frames_ns();
            self.seen.push((ctx.tick, ctx.release_ns, announced));
            o
        }
        fn enter_safe_state(&mut self) {
            self.inner.enter_safe_state()
        }
    }
    let codec = dct_signals::Codec::embedded().expect("embedded DBC");
    let periods_ticks: Vec<u64> = TxSchedule::for_node(&codec, "BENCH")
        .entries()
        .map(|(_, period_us)| period_us * 1000 / PERIOD_NS)
        .collect();
    for scale in [1.0, 3.0] {
        let clock = ManualClock::new(0);
        let shared = RtShared::new();
        let (task, link) = sim_task(&clock, scale, shared.clone());
        let mut watch = Announcements {
            inner: task,
            link,
            seen: Vec::new(),
        };
        run(&mut watch, clock, scale, shared);
        assert_eq!(watch.seen.len(), TICKS as usize);
        let wall_period_ns = (PERIOD_NS as f64 * scale) as u64;
        let t0 = watch.seen[0].1;
        for &(k, release_ns, announced) in &watch.seen {
            assert_eq!(release_ns, t0 + k * wall_period_ns, "no lag on this clock");
            let next = periods_ticks.iter().map(|p| (k / p + 1) * p).min().unwrap();
            assert_eq!(
                announced,
                Some(t0 + next * wall_period_ns),
                "scale {scale}: after tick {k} the next bench frames are due in tick {next}"
            );
        }
        watch.link.stop();
    }
}

/// A bus that takes no frame while the hand-driven clock is in `sends`: a send started
/// then waits (in real time) until the clock has left it, as a tx thread that lost its CPU
/// would (10 s at most: a hang, not a result); and that hands over no frame received
/// while the clock is in `receipts` before the clock has left it, as a starved rx thread
/// would (the frames keep their arrival time).
struct HeldBus {
    inner: dct_can::VirtualNode,
    clock: ManualClock,
    sends: std::ops::Range<u64>,
    receipts: std::ops::Range<u64>,
}

impl HeldBus {
    fn held(&self, hold: &std::ops::Range<u64>) -> bool {
        hold.contains(&dct_rt::Clock::now_ns(&self.clock))
    }
}

impl Bus for HeldBus {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn fd_capable(&self) -> bool {
        self.inner.fd_capable()
    }
    fn send(&self, frame: &dct_signals::Frame) -> Result<(), BusError> {
        wait_until(|| !self.held(&self.sends));
        self.inner.send(frame)
    }
    fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError> {
        let got = self.inner.recv(timeout)?;
        if got.is_some() {
            wait_until(|| !self.held(&self.receipts));
        }
        Ok(got)
    }
    fn reconnect(&self) -> Result<(), BusError> {
        self.inner.reconnect()
    }
}

/// The sim task, waiting after each tick (in real time) until its link has handed every
/// queued frame to the bus, except while the clock is in the bus's hold: so a frame leaves
/// at the hand-driven time of its own tick, or, when held, at the first tick past the hold.
struct InStepWithLink<T> {
    inner: T,
    link: LinkHandle,
    clock: ManualClock,
    hold_ns: std::ops::Range<u64>,
}

impl<T: TickTask> TickTask for InStepWithLink<T> {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        let o = self.inner.tick(ctx);
        if !self.hold_ns.contains(&dct_rt::Clock::now_ns(&self.clock)) {
            wait_until(|| self.link.counts().tx_in_queue() == 0);
        }
        o
    }
    fn enter_safe_state(&mut self) {
        self.inner.enter_safe_state()
    }
}

/// A sim task and its link on a hand-driven clock, the link's bus a [`HeldBus`] on the
/// virtual bus `vbus` (for a TCU node to join).
struct HeldRig {
    clock: ManualClock,
    shared: Arc<RtShared>,
    vbus: VirtualBus,
    task: SimTask<BenchFrames>,
    link: LinkHandle,
}

/// The rig of the held-bus tests: the bus holds its sends in `sends` and its receipts in
/// `receipts` (ns of the hand-driven clock).
fn held_rig(
    sends: std::ops::Range<u64>,
    receipts: std::ops::Range<u64>,
    link_config: LinkConfig,
) -> HeldRig {
    let clock = ManualClock::new(0);
    let shared = RtShared::new();
    let vbus = VirtualBus::with_clock("vbench", Arc::new(clock.clone()));
    let held = HeldBus {
        inner: vbus.node(4096),
        clock: clock.clone(),
        sends,
        receipts,
    };
    let (task, link) = sim_task_on(&clock, 1.0, shared.clone(), Arc::new(held), link_config);
    HeldRig {
        clock,
        shared,
        vbus,
        task,
        link,
    }
}

/// The hold of the held-bus tests: from 50 ms, `hold_us` long (ns of the hand-driven clock).
fn hold_from_50_ms(hold_us: u64) -> std::ops::Range<u64> {
    50_000_000..50_000_000 + hold_us * 1000
}

/// The stall log of a finished held-bus run, whose ticks must all have been on time.
fn ticks_on_time(task: SimTask<BenchFrames>) -> StallLog {
    let TaskEnd { stalls, .. } = task.finish();
    assert!(stalls.max_lag_ms < 1e-9, "every tick on time: {stalls:?}");
    stalls
}

/// Runs the first 0.2 s of runup_a with every tick on time, but the bench's link holding
/// its frames from 50 ms for `hold_us`; returns the bench faults, ticks' and link's.
fn run_with_link_held(hold_us: u64) -> StallLog {
    let hold = hold_from_50_ms(hold_us);
    let link_config = LinkConfig {
        peer_timeouts: dct_bench::realtime::reference_tcu_timeouts().expect("TCU timeouts"),
        ..LinkConfig::default()
    };
    let rig = held_rig(hold.clone(), 0..0, link_config);
    let mut in_step = InStepWithLink {
        inner: rig.task,
        link: rig.link,
        clock: rig.clock.clone(),
        hold_ns: hold,
    };
    run(&mut in_step, rig.clock, 1.0, rig.shared);
    let stalls = ticks_on_time(in_step.inner);
    let report = in_step.link.stop();
    stalls.with_late_sends(&report.late_sends, report.late_sends_not_recorded)
}

#[test]
fn frames_held_in_the_link_just_under_the_tcu_timeout_keep_the_verdicts() {
    // The frame due at 50 ms is released up to a tick after the hold begins, so it
    // leaves 3.9-4.0 ms late: under the 4 ms BENCH_ClutchFb tolerates.
    let faults = run_with_link_held(3_990);
    verdicts_pass(&faults);
}

#[test]
fn frames_held_in_the_link_past_the_tcu_timeout_are_a_bench_fault_with_ticks_on_time() {
    let faults = run_with_link_held(4_200);
    let e = the_one_fault(&faults, BenchFaultSource::Link);
    // BENCH_ClutchFb (2 ms) is due at 50 ms, released up to a tick after the hold began,
    // and leaves 4.1-4.2 ms late, past its 4 ms; the slower messages held with it stay
    // within theirs.
    assert!((e.start_s - 0.05).abs() < 1e-9, "{e:?}");
    assert!((4.1 - 1e-9..=4.2 + 1e-9).contains(&e.max_lag_ms), "{e:?}");
    assert_eq!(e.timeouts_crossed, vec!["BENCH_ClutchFb 6 ms".to_string()]);
    let line = tcu_verdicts_are_invalid(&faults);
    assert!(
        line.starts_with("the bench's ticks were on time but its frames reached the bus up to 4."),
        "{line}"
    );
}

/// The sim task measures how long the TCU's frames waited from their arrival (the bus's
/// timestamp, here the hand-driven clock) to the start of the tick that applied them.
#[test]
fn the_tcu_frames_wait_from_their_arrival_to_the_tick_that_applies_them() {
    struct SendsAfter<T> {
        inner: T,
        tcu: dct_can::VirtualNode,
        link: LinkHandle,
        at: u64,
        frame: dct_signals::Frame,
    }
    impl<T: TickTask> TickTask for SendsAfter<T> {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            let o = self.inner.tick(ctx);
            if ctx.tick == self.at {
                // Arrives at this tick's time, after its frames were drained: the next
                // tick applies it, a period later.
                self.tcu.send(&self.frame).expect("virtual bus");
                until_received(&self.link);
            }
            o
        }
        fn enter_safe_state(&mut self) {
            self.inner.enter_safe_state()
        }
    }
    let clock = ManualClock::new(0);
    let shared = RtShared::new();
    let vbus = VirtualBus::with_clock("vbench", Arc::new(clock.clone()));
    let bench = Arc::new(vbus.node(4096));
    let (task, link) = sim_task_on(&clock, 1.0, shared.clone(), bench, LinkConfig::default());
    let frame = tcu_clutch_cmd();
    let mut task = SendsAfter {
        inner: task,
        tcu: vbus.node(4096),
        link,
        at: 10,
        frame,
    };
    run(&mut task, clock, 1.0, shared);
    let TaskEnd { rx_latency, .. } = task.inner.finish();
    task.link.stop();
    let l = rx_latency.expect("one TCU frame applied");
    assert_eq!(l.frames, 1);
    // One period (100 us) on this clock, more only if the rx thread was starved.
    assert!((100.0 - 0.1..=1_000.0).contains(&l.max_us), "{l:?}");
}

/// Runs the first 0.2 s of runup_a with every tick on time, a TCU frame arriving at 50 ms
/// and the bench's receive path holding it for `hold_us`; returns the bench faults.
fn run_with_receipt_held(hold_us: u64) -> StallLog {
    /// Sends the TCU frame after tick `at`; after the hold, waits (real time) until the
    /// link has received it, so that the next tick applies it.
    struct TcuSendsOnce<T> {
        inner: T,
        tcu: dct_can::VirtualNode,
        link: LinkHandle,
        at: u64,
        until_ns: u64,
        frame: dct_signals::Frame,
        waited: bool,
    }
    impl<T: TickTask> TickTask for TcuSendsOnce<T> {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            let o = self.inner.tick(ctx);
            if ctx.tick == self.at {
                self.tcu.send(&self.frame).expect("virtual bus");
            }
            if ctx.release_ns >= self.until_ns && !self.waited {
                self.waited = true;
                until_received(&self.link);
            }
            o
        }
        fn enter_safe_state(&mut self) {
            self.inner.enter_safe_state()
        }
    }
    let hold = hold_from_50_ms(hold_us);
    let until_ns = hold.end;
    let rig = held_rig(0..0, hold, LinkConfig::default());
    let mut task = TcuSendsOnce {
        inner: rig.task,
        tcu: rig.vbus.node(4096),
        link: rig.link,
        at: 500,
        until_ns,
        frame: tcu_clutch_cmd(),
        waited: false,
    };
    run(&mut task, rig.clock, 1.0, rig.shared);
    let stalls = ticks_on_time(task.inner);
    task.link.stop();
    stalls
}

#[test]
fn a_tcu_frame_the_bench_applies_just_under_its_tolerance_late_keeps_the_verdicts() {
    // Sent at tick 500, applied the tick after the first release past the hold: 3.5 ms
    // and up to two ticks more, under the 4 ms (6 ms timeout of a 2 ms cycle) tolerated.
    let faults = run_with_receipt_held(3_500);
    verdicts_pass(&faults);
}

#[test]
fn a_tcu_frame_the_bench_applies_past_its_tolerance_late_is_a_bench_fault() {
    let faults = run_with_receipt_held(4_200);
    let e = the_one_fault(&faults, BenchFaultSource::Receive);
    assert!((4.2 - 1e-9..=4.4 + 1e-9).contains(&e.max_lag_ms), "{e:?}");
    assert_eq!(e.timeouts_crossed, vec!["TCU_ClutchCmd 6 ms".to_string()]);
    let line = tcu_verdicts_are_invalid(&faults);
    assert!(
        line.starts_with("the bench's ticks were on time but it applied the TCU's frames up to 4."),
        "{line}"
    );
}

/// Waits (real time, 20 us naps) until `done`; 10 s at most: a hang, not a result.
fn wait_until(done: impl Fn() -> bool) {
    let start = Instant::now();
    while !done() && start.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_micros(20));
    }
}

/// Waits until `link` has received a frame, and a little more: it is counted before it is
/// queued for the sim thread.
fn until_received(link: &LinkHandle) {
    wait_until(|| link.counts().rx_frames > 0);
    std::thread::sleep(Duration::from_millis(20));
}

/// A `TCU_ClutchCmd` frame (its payload is not what these tests look at).
fn tcu_clutch_cmd() -> dct_signals::Frame {
    let codec = dct_signals::Codec::embedded().expect("embedded DBC");
    let cmd = codec
        .messages()
        .find(|m| m.name() == "TCU_ClutchCmd")
        .expect("TCU_ClutchCmd");
    dct_signals::Frame::new(cmd.def().id, false, false, &[0; 8]).expect("frame")
}
