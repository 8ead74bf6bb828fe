//! A stall of the bench, injected on a hand-driven clock (no real sleeping): the real sim
//! task (plant, bench frames, link) on the executive's tick loop, one tick made to take
//! as long as the test says. A lag just under what the TCU's fastest timeout tolerates
//! (4 ms: 6 ms timeout less the 2 ms cycle of `BENCH_ClutchFb`) keeps the TCU's verdicts;
//! one just over makes them INVALID and the run a bench fault. The bench's own deadline
//! criterion is judged either way. On the same clock: the sim task tells its link when the
//! next bench frames come.

use dct_bench::frames::BenchFrames;
use dct_bench::plant_core::PlantCore;
use dct_bench::realtime::{LiveBench, Record, SimTask, StallLog, StallWatch, TaskEnd};
use dct_bench::replay::bench_frames_for;
use dct_bench::verdicts;
use dct_can::{LinkConfig, LinkHandle, TxSchedule, VirtualBus};
use dct_rt::{ManualClock, RtConfig, RtShared, TickContext, TickLoop, TickOutcome, TickTask};
use dct_scenario::{
    judge_all, CriterionKind, CriterionSpec, Judges, Outcome, RunFacts, Scenario, ScenarioOutcome,
};
use std::path::Path;
use std::sync::Arc;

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
    let scenario = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml"),
    )
    .expect("runup_a");
    let core = PlantCore::new(
        &scenario,
        bench_frames_for(&scenario).expect("bench frames"),
    )
    .expect("plant");
    let bus = VirtualBus::with_clock("vbench", Arc::new(clock.clone()));
    let node = bus.node(4096);
    let codec = Arc::new(dct_signals::Codec::embedded().expect("embedded DBC"));
    let (port, link) = dct_can::link::start(
        Arc::new(node),
        codec,
        Arc::new(clock.clone()),
        &LinkConfig::default(),
        None,
    )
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
    assert!(stalls.episodes.is_empty(), "{stalls:?}");
    let f = facts(&stalls);
    let v = judge_all(&criteria(), &f);
    assert!(v.iter().all(|v| v.outcome == Outcome::Pass), "{v:?}");
    assert_eq!(ScenarioOutcome::of(&v), ScenarioOutcome::Pass);
    assert_eq!(verdicts::closing_line(&f, &v, 10_000.0, None), "PASS");
}

#[test]
fn a_stall_just_over_the_tcu_timeout_invalidates_the_tcu_verdicts() {
    let stalls = run_with_lag(4_010);
    assert_eq!(stalls.episodes.len(), 1, "{stalls:?}");
    let e = &stalls.episodes[0];
    // Tick 1001 (0.1001 s) started 4.01 ms late; the catch-up ticks after it start 100 µs
    // less late each (they cost nothing on this clock), so one tick was over 4 ms.
    assert!((e.start_s - 0.1001).abs() < 1e-9, "{e:?}");
    assert!((e.max_lag_ms - 4.01).abs() < 1e-9, "{e:?}");
    assert_eq!(e.timeouts_crossed, vec!["BENCH_ClutchFb 6 ms".to_string()]);
    let f = facts(&stalls);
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
    assert!(
        line.starts_with("this machine could not hold 10 kHz (longest stall 4.0 ms"),
        "{line}"
    );
    assert!(!line.contains("PASS"));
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
