//! The bench and the reference TCU exchanging frames on the virtual bus, tick by tick on
//! simulated time: the plant (bench-configs/dct_paper.toml, scenario runup_a) on one node,
//! a `CanTcu` on the other. Also: E2E faults noticed by the TCU, a silent TCU noticed by the
//! bench, the bus path against the direct lockstep path (the `dct-tcu` node and binary:
//! tests/integration/tcu_node.rs).

use std::sync::Arc;
use std::time::Duration;

use dct_bench::frames::{
    BenchCommands, BenchFrames, BenchState, BenchStatus, CommandSource, FallbackConfig,
};
use dct_bench::lockstep::{plant_inputs, tcu_inputs};
use dct_can::{
    Bus, FaultConfig, FaultKind, FaultSpec, ManualClock, SupervisionConfig, VirtualBus, VirtualNode,
};
use dct_model::{DriveLine, DriveLineOutputs};
use dct_scenario::Scenario;
use dct_signals::Codec;
use dct_tcu::can_tcu::{silent_from, BenchLink, CanTcu, CanTcuConfig};
use dct_tcu::{ShiftPhase, Tcu, TcuOutputs};

use crate::common;
use common::{codec, driveline, scenario};

/// Plant and bench frames on one node, the CAN TCU on another, one 100 µs tick at a time.
struct Exchange {
    scenario: Scenario,
    plant: DriveLine,
    bench: BenchFrames,
    tcu: CanTcu,
    clock: Arc<ManualClock>,
    bench_node: VirtualNode,
    tcu_node: VirtualNode,
    _bus: VirtualBus,
    dt_us: u64,
    k: u64,
    /// While false the TCU neither reads nor sends: a silent TCU.
    tcu_running: bool,
}

impl Exchange {
    fn new(name: &str, bench_faults: FaultConfig) -> Self {
        Self::with_tcu(name, bench_faults, CanTcuConfig::default())
    }

    fn with_tcu(name: &str, bench_faults: FaultConfig, tcu_can: CanTcuConfig) -> Self {
        let scenario = scenario(name);
        let (plant, tcu_cfg) = driveline(&scenario);
        let codec = codec();
        let bench = BenchFrames::new(codec.clone(), bench_faults, SupervisionConfig::default())
            .expect("bench frames");
        let tcu = CanTcu::new(codec, tcu_cfg, tcu_can).expect("CAN TCU");
        let clock = Arc::new(ManualClock::new(0));
        let bus = VirtualBus::with_clock("vbus", clock.clone());
        let dt_us = (scenario.tick_s() * 1e6).round() as u64;
        assert_eq!(dt_us, 100, "the scenario runs at 10 kHz");
        Self {
            bench_node: bus.node(4096),
            tcu_node: bus.node(4096),
            _bus: bus,
            scenario,
            plant,
            bench,
            tcu,
            clock,
            dt_us,
            k: 0,
            tcu_running: true,
        }
    }

    fn t_us(&self) -> u64 {
        self.k * self.dt_us
    }

    fn t_s(&self) -> f64 {
        self.t_us() as f64 * 1e-6
    }

    /// One tick: the bench applies what arrived, steps the plant and sends what is due;
    /// then the TCU reads, steps when due and answers (its frames reach the bench on the
    /// next tick, as they would over a bus).
    fn tick(&mut self) -> BenchCommands {
        let t = self.t_us();
        self.clock.set_ns(t * 1000);
        while let Some(rx) = self.bench_node.recv(Duration::ZERO).expect("bus up") {
            self.bench.on_rx(t, &rx.frame);
        }
        let cmds = self.bench.commands(t);
        let d = self.scenario.driver.sample(t as f64 * 1e-6);
        let dt = self.dt_us as f64 * 1e-6;
        let o = self.plant.step(&cmds.plant_inputs(&d), dt);
        let status = BenchStatus {
            sim_time_s: t as f64 * 1e-6,
            deadline_misses: 0,
            state: BenchState::Running,
        };
        let node = &self.bench_node;
        self.bench.transmit(t, o, &d, &status, |f| {
            node.send(&f).expect("bus up");
        });
        while let Some(rx) = self.tcu_node.recv(Duration::ZERO).expect("bus up") {
            if self.tcu_running {
                self.tcu.on_rx(t, &rx.frame);
            }
        }
        if self.tcu_running {
            let node = &self.tcu_node;
            self.tcu.tick(t, |f| {
                node.send(&f).expect("bus up");
            });
        }
        self.k += 1;
        cmds
    }
}

#[test]
fn runup_reaches_second_gear_over_the_virtual_bus() {
    let mut x = Exchange::new("runup_a.toml", FaultConfig::default());
    let mut second_at = None;
    while x.t_s() < 4.0 {
        let cmds = x.tick();
        let s = cmds.tcu.unwrap_or_default();
        let o = x.plant.outputs();
        if s.current_gear == 2
            && s.phase == ShiftPhase::Running
            && o.synchro[1].engaged_gear == 2
            && o.clutch[1].stuck
        {
            second_at = Some(x.t_s());
            break;
        }
    }
    let t2 = second_at.expect("2nd gear engaged, clutch 2 locked, within 4 s simulated");
    eprintln!("2nd gear running at {t2:.4} s");
    let bench = x.bench.summary();
    let tcu = x.tcu.summary();
    assert!(bench.rx.applied > 1000, "{:?}", bench.rx);
    assert_eq!(bench.rx.rejected + bench.rx.stale + bench.rx.invalid, 0);
    assert_eq!(bench.fallback.hold_events, 0);
    assert_eq!(bench.source_at_end, CommandSource::Live);
    assert_eq!(tcu.link, BenchLink::Ok);
    assert_eq!(tcu.counts.lost_events, 0);
    assert_eq!(tcu.counts.frames_rejected + tcu.counts.frames_stale, 0);
    for m in bench
        .supervision
        .messages
        .iter()
        .chain(&tcu.supervision.messages)
    {
        let c = &m.counts;
        assert_eq!(
            (
                c.crc_errors,
                c.counter_repeated,
                c.counter_skipped,
                c.timeouts
            ),
            (0, 0, 0, 0),
            "{}: {c:?}",
            m.message
        );
    }
}

#[test]
fn crc_corruption_on_trans_speeds_is_noticed_by_the_tcu() {
    let (start_s, end_s) = (1.0, 1.2);
    let faults = FaultConfig {
        faults: vec![FaultSpec {
            message: "BENCH_TransSpeeds".into(),
            start_s,
            end_s,
            fault: FaultKind::CrcCorrupt,
        }],
    };
    let mut x = Exchange::new("runup_a.toml", faults);
    let (mut lost_at, mut bench_saw_flag_at) = (None, None);
    while x.t_s() < 1.8 {
        let cmds = x.tick();
        if lost_at.is_none() && x.tcu.link() == BenchLink::Lost {
            lost_at = Some(x.t_s());
            assert_eq!(x.tcu.outputs().phase, ShiftPhase::Safe);
            assert_eq!(x.tcu.outputs().clutch_force_cmd_n, [0.0; 2]);
        }
        let s = cmds.tcu.unwrap_or_default();
        if bench_saw_flag_at.is_none() && s.faults.bus_rx && s.phase == ShiftPhase::Safe {
            bench_saw_flag_at = Some(x.t_s());
        }
    }
    let lost_at = lost_at.expect("the TCU noticed the corrupt frames");
    let flag_at = bench_saw_flag_at.expect("the bench saw TcuFaultBusRx in TCU_Status");
    eprintln!("TCU lost the bench at {lost_at:.4} s, bench saw the flag at {flag_at:.4} s");
    // Three corrupt frames in a row (corrupt_after) at 5 ms: noticed within ~15 ms.
    assert!(lost_at > start_s && lost_at < start_s + 0.02, "{lost_at}");
    assert!(flag_at >= lost_at && flag_at < lost_at + 0.025, "{flag_at}");

    let tcu = x.tcu.summary();
    for m in &tcu.supervision.messages {
        let expected = if m.message == "BENCH_TransSpeeds" {
            // Every frame of the window, one per 5 ms, and only those.
            ((end_s - start_s) / 0.005).round() as u64
        } else {
            0
        };
        assert_eq!(m.counts.crc_errors, expected, "{}", m.message);
    }
    assert!(x.tcu.health().corrupt_events() >= 1);
    assert_eq!(tcu.counts.lost_events, 1);
    assert_eq!(
        tcu.counts.recoveries, 1,
        "the TCU came back after the window"
    );
    assert_eq!(x.tcu.link(), BenchLink::Ok);
    assert_ne!(x.tcu.outputs().phase, ShiftPhase::Safe);
    // The bench's own view of the TCU stayed clean: only its frames were faulted.
    let bench = x.bench.summary();
    assert_eq!(bench.rx.rejected, 0);
    assert_eq!(bench.fallback.hold_events, 0);
}

#[test]
fn a_silent_tcu_is_noticed_and_the_bench_goes_safe() {
    let mut x = Exchange::new("runup_a.toml", FaultConfig::default());
    let fallback = FallbackConfig::default();
    while x.t_s() < 1.0 {
        x.tick();
    }
    assert!(!x.bench.health().is_silent());
    let stop_s = x.t_s();
    x.tcu_running = false;
    let (mut silent_at, mut safe_at, mut saw_holding) = (None, None, false);
    let health = x.bench.health();
    while x.t_s() < stop_s + 0.6 {
        let cmds = x.tick();
        if silent_at.is_none() && health.is_silent() {
            silent_at = Some(x.t_s());
        }
        saw_holding |= cmds.source == CommandSource::Holding;
        if safe_at.is_none() && cmds.source == CommandSource::Safe {
            safe_at = Some(x.t_s());
            assert_eq!(cmds.actuators.clutch_force_cmd_n, [0.0; 2]);
            assert!(cmds.actuators.synchro.iter().all(|s| s.target_gear == 0));
            assert_eq!(cmds.actuators.torque_reduction_nm, 0.0);
        }
    }
    let silent_at = silent_at.expect("health().is_silent() after the TCU stopped");
    let safe_at = safe_at.expect("the bench reached its safe state");
    eprintln!("TCU stopped at {stop_s:.4} s: silent at {silent_at:.4} s, safe at {safe_at:.4} s");
    // The clutch command times out first: 3 cycles of 2 ms after its last frame.
    assert!(silent_at - stop_s <= 0.0075, "{silent_at}");
    assert!(
        saw_holding,
        "the last commands are held before the safe state"
    );
    let hold_s = fallback.hold_ms * 1e-3;
    assert!((safe_at - silent_at - hold_s).abs() <= 2e-4, "{safe_at}");
    // The plant followed: both clutches open, both sleeves out of gear.
    assert_plant_safe(x.plant.outputs());
    let s = x.bench.summary();
    assert_eq!((s.fallback.hold_events, s.fallback.safe_events), (1, 1));
    assert!(s.supervision.silent_now);
}

#[test]
fn a_tcu_falling_silent_mid_shift_brings_the_bench_to_its_safe_state() {
    let silent_s = 2.0;
    let tcu_can = CanTcuConfig {
        faults: silent_from(&codec(), silent_s),
        ..CanTcuConfig::default()
    };
    let mut x = Exchange::with_tcu("runup_a.toml", FaultConfig::default(), tcu_can);
    while x.t_s() < silent_s {
        x.tick();
    }
    assert_eq!(x.tcu.outputs().phase, ShiftPhase::Crossing, "mid-shift");
    let (mut silent_at, mut safe_at) = (None, None);
    while x.t_s() < silent_s + 0.5 {
        let cmds = x.tick();
        if silent_at.is_none() && cmds.tcu_silent {
            silent_at = Some(x.t_s());
        }
        if safe_at.is_none() && cmds.source == CommandSource::Safe {
            safe_at = Some(x.t_s());
        }
    }
    let silent_at = silent_at.expect("the bench noticed");
    let safe_at = safe_at.expect("the bench went safe");
    eprintln!("TCU silent from {silent_s} s: noticed {silent_at:.4} s, safe {safe_at:.4} s");
    assert!(silent_at - silent_s <= 0.0075);
    assert!(safe_at - silent_at <= FallbackConfig::default().hold_ms * 1e-3 + 2e-4);
    assert_plant_safe(x.plant.outputs());
    // The TCU itself kept running: only its frames were dropped.
    let tcu = x.tcu.summary();
    assert!(tcu.tx.dropped_by_fault > 100, "{:?}", tcu.tx);
    assert_eq!(tcu.link, BenchLink::Ok);
}

/// The plant in the bench's safe state: both clutches open, both sleeves out of gear.
fn assert_plant_safe(o: &DriveLineOutputs) {
    assert!(
        o.clutch.iter().all(|c| c.clamp_force_n < 1.0),
        "{:?}",
        o.clutch
    );
    assert!(
        o.synchro.iter().all(|s| s.engaged_gear == 0),
        "{:?}",
        o.synchro
    );
}

/// (time s, phase, gear, target gear) at each change of the TCU's decisions.
type Decisions = Vec<(f64, ShiftPhase, u8, u8)>;

fn record(decisions: &mut Decisions, t: f64, o: &TcuOutputs) {
    let key = (o.phase, o.current_gear, o.target_gear);
    if decisions.last().map(|d| (d.1, d.2, d.3)) != Some(key) {
        decisions.push((t, key.0, key.1, key.2));
    }
}

/// The direct path of `dct-bench sim`: the TCU reads the plant every tick.
fn lockstep_decisions(name: &str, until_s: f64) -> Decisions {
    let s = scenario(name);
    let (mut plant, cfg) = driveline(&s);
    let mut tcu = Tcu::new(cfg);
    let dt = s.tick_s();
    let mut out = Vec::new();
    let mut k = 0u64;
    while (k as f64) * dt < until_s {
        let t = k as f64 * dt;
        let d = s.driver.sample(t);
        let cmd = *tcu.step(&tcu_inputs(plant.outputs(), &d));
        record(&mut out, t, &cmd);
        plant.step(&plant_inputs(&cmd, &d), dt);
        k += 1;
    }
    out
}

fn bus_decisions(name: &str, until_s: f64) -> Decisions {
    let mut x = Exchange::new(name, FaultConfig::default());
    let mut out = Vec::new();
    while x.t_s() < until_s {
        x.tick();
        if x.tcu.link() != BenchLink::Waiting {
            record(&mut out, x.t_s(), x.tcu.outputs());
        }
    }
    out
}

/// One shift as the decisions show it: (from, to, crossing start s, crossing end s, end s).
type Shift = (u8, u8, f64, f64, f64);

fn shifts(v: &Decisions) -> Vec<Shift> {
    let mut r = Vec::new();
    let mut crossing: Option<(u8, u8, f64)> = None;
    let mut inertia_at = None;
    for d in v {
        match d.1 {
            ShiftPhase::Crossing => crossing = Some((d.2, d.3, d.0)),
            ShiftPhase::Inertia => inertia_at = Some(d.0),
            ShiftPhase::Running => {
                if let (Some((from, to, t0)), Some(t1)) = (crossing.take(), inertia_at.take()) {
                    r.push((from, to, t0, t1, d.0));
                }
            }
            _ => {}
        }
    }
    r
}

fn cycle_s(codec: &Codec, message: &str) -> f64 {
    let m = codec.message(message).expect("message in the DBC");
    f64::from(m.def().cycle_time_ms.expect("periodic")) * 1e-3
}

/// The bus path against the direct path, closed loop over `until_s` of the run-up.
///
/// - The same decisions in the same order.
/// - Each clutch crossing (a time ramp) lasts as long, to within a TCU cycle and a tick.
/// - Each shift time (crossing start to the end of the inertia phase, which ends on a
///   slip threshold of engine against shaft speed) agrees to within the periods of the two
///   frames that carry those speeds, plus a TCU cycle and a tick: the DBC's resolution in
///   time.
/// - Each crossing starts within `drift_s`. The upshift triggers on an engine speed that
///   carries a ±30 rpm driveline oscillation of about 50 Hz, which the 10 ms engine frame
///   samples at its own phase, so one path may see the threshold crossed an oscillation
///   later; these offsets add up along the run (the two plants then drift apart).
///   Strategy (a)'s pre-selection starts on a predicted speed (filtered derivative), even
///   more sensitive to that sampling: its start time is printed, not compared.
fn compare(name: &str, until_s: f64, drift_s: f64) {
    let codec = codec();
    let tick_s = 1e-4;
    let tcu_cycle_s = CanTcuConfig::default().cycle_us as f64 * 1e-6;
    let crossing_tol = tcu_cycle_s + tick_s + 1e-9;
    let shift_tol = cycle_s(&codec, "BENCH_Engine")
        + cycle_s(&codec, "BENCH_TransSpeeds")
        + tcu_cycle_s
        + tick_s
        + 1e-9;
    let direct = lockstep_decisions(name, until_s);
    let bus = bus_decisions(name, until_s);
    eprintln!("{name}: direct / bus");
    for (i, d) in direct.iter().enumerate() {
        let b = bus.get(i);
        eprintln!(
            "  {:?} {}->{}: {:.4} s / {}",
            d.1,
            d.2,
            d.3,
            d.0,
            b.map_or("-".into(), |b| format!(
                "{:.4} s ({:+.1} ms)",
                b.0,
                (b.0 - d.0) * 1e3
            ))
        );
    }
    let keys = |v: &Decisions| v.iter().map(|d| (d.1, d.2, d.3)).collect::<Vec<_>>();
    assert_eq!(
        keys(&direct),
        keys(&bus),
        "the same decisions in the same order"
    );
    let (sd, sb) = (shifts(&direct), shifts(&bus));
    assert!(!sd.is_empty(), "the window covers at least the 1-2 shift");
    assert_eq!(sd.len(), sb.len());
    for (d, b) in sd.iter().zip(&sb) {
        let (shift_d, shift_b) = (d.4 - d.2, b.4 - b.2);
        eprintln!(
            "  shift {}-{}: {:.1} ms / {:.1} ms (crossing {:.1} / {:.1} ms), start {:+.1} ms",
            d.0,
            d.1,
            shift_d * 1e3,
            shift_b * 1e3,
            (d.3 - d.2) * 1e3,
            (b.3 - b.2) * 1e3,
            (b.2 - d.2) * 1e3
        );
        assert_eq!((d.0, d.1), (b.0, b.1));
        assert!(
            ((b.3 - b.2) - (d.3 - d.2)).abs() <= crossing_tol,
            "crossing {}-{}",
            d.0,
            d.1
        );
        assert!(
            (shift_b - shift_d).abs() <= shift_tol,
            "shift {}-{} took {:.1} ms on the bus, {:.1} ms direct (tolerance {:.1} ms)",
            d.0,
            d.1,
            shift_b * 1e3,
            shift_d * 1e3,
            shift_tol * 1e3
        );
        assert!(
            (b.2 - d.2).abs() <= drift_s,
            "shift {}-{} started {:+.1} ms apart",
            d.0,
            d.1,
            (b.2 - d.2) * 1e3
        );
    }
}

/// See [`compare`]: the crossings of the first three shifts start within this of each other.
const DRIFT_S: f64 = 0.05;

#[test]
fn bus_and_direct_paths_give_the_same_decisions() {
    compare("runup_a.toml", 4.5, DRIFT_S);
}

#[test]
fn bus_and_direct_paths_agree_for_strategy_b() {
    compare("runup_b.toml", 4.5, DRIFT_S);
}

#[test]
fn the_exchange_allocates_nothing_per_tick() {
    let mut x = Exchange::new("runup_a.toml", FaultConfig::default());
    while x.t_s() < 0.5 {
        x.tick();
    }
    // Launch end and the whole 1-2 shift: every path of on_rx, commands, transmit, tick.
    // (`allocations_during` first checks that the counter sees this thread.)
    let (allocations, gear) = dct_testkit::allocations_during(|| {
        let mut gear = 0;
        while x.t_s() < 2.6 {
            gear = x.tick().tcu.map_or(0, |s| s.current_gear);
        }
        gear
    });
    assert_eq!(gear, 2, "the window covers the 1-2 shift");
    assert_eq!(
        allocations, 0,
        "{allocations} allocations in 2.1 s of ticks"
    );
}

#[test]
fn bench_and_tcu_sides_can_move_to_their_threads() {
    fn send<T: Send>() {}
    send::<BenchFrames>();
    send::<CanTcu>();
}
