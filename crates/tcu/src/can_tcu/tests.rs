//! The CAN wrapper against a scripted bench: start-up, stale and invalid frames, loss of the
//! bench's frames (timeout and E2E), safe state and recovery.

use super::*;
use crate::controller::DriverLever;
use dct_can::{FaultKind, FaultSpec};
use dct_messages::meaning::{rpm_from_rad_s, RAD_S_PER_RPM};
use dct_messages::*;

fn calibration() -> TcuConfig {
    let text = include_str!("../../../../bench-configs/tcu_reference.toml");
    toml::from_str(text).expect("reference calibration parses")
}

fn codec() -> Arc<Codec> {
    Arc::new(Codec::embedded().expect("embedded DBC"))
}

/// A bench that sends constant values: 1st gear engaged and locked, engine at 1800 rpm.
struct ScriptedBench {
    tx: Transmitter,
    values: BenchValues,
}

/// What the scripted bench sends.
struct BenchValues {
    engine_rpm: f64,
    /// What `BENCH_SyncFb` reports for the odd shaft.
    odd_state: SyncState,
}

impl ScriptedBench {
    fn new(codec: Arc<Codec>, faults: &FaultConfig) -> Self {
        Self {
            tx: Transmitter::new(codec, NODE_BENCH, faults).unwrap(),
            values: BenchValues {
                engine_rpm: 1800.0,
                odd_state: SyncState::Engaged,
            },
        }
    }

    fn tick(&mut self, now_us: u64, out: &mut Vec<Frame>) {
        let values = &self.values;
        self.tx.tick(
            now_us,
            |_, p| {
                if let Some(m) = values.message(p.frame(), now_us) {
                    m.fill(p);
                }
            },
            |f| out.push(f),
        );
    }
}

impl BenchValues {
    fn message(&self, frame: &Frame, now_us: u64) -> Option<BusMessage> {
        let rpm = self.engine_rpm;
        Some(match frame.id {
            BenchClutchFb::ID => BusMessage::BenchClutchFb(BenchClutchFb {
                clutch1_force_actual_n: 10_000.0,
                clutch2_force_actual_n: 0.0,
            }),
            BenchTransSpeeds::ID => BusMessage::BenchTransSpeeds(BenchTransSpeeds {
                input_shaft_odd_speed_rpm: rpm,
                input_shaft_even_speed_rpm: 0.0,
                output_shaft_speed_rpm: rpm / 3.50869,
            }),
            BenchSyncFb::ID => BusMessage::BenchSyncFb(BenchSyncFb {
                fork_pos_odd_mm: 8.0,
                sync_state_odd: self.odd_state,
                engaged_gear_odd: Gear::Gear1,
                ..BenchSyncFb::default()
            }),
            BenchEngine::ID => BusMessage::BenchEngine(BenchEngine {
                engine_speed_rpm: rpm,
                engine_torque_actual_nm: 100.0,
                pedal_position_pct: 30.0,
            }),
            BenchDriver::ID => BusMessage::BenchDriver(BenchDriver {
                selector_lever: SelectorLever::D,
                ..BenchDriver::default()
            }),
            BenchVehicle::ID => BusMessage::BenchVehicle(BenchVehicle {
                vehicle_speed_km_h: 18.0,
                oil_temperature_degc: 80.0,
            }),
            BenchStatus::ID => BusMessage::BenchStatus(BenchStatus {
                bench_state: BenchState::Running,
                sim_time_s: now_us as f64 * 1e-6,
                deadline_misses: 0.0,
            }),
            _ => return None,
        })
    }
}

/// Runs bench and TCU on 100 µs ticks from `from_us` to `to_us`; the bench sends only
/// while `bench_on(t)`. Returns every frame the TCU sent, in order.
fn run(
    bench: &mut ScriptedBench,
    tcu: &mut CanTcu,
    from_us: u64,
    to_us: u64,
    bench_on: impl Fn(u64) -> bool,
) -> Vec<Frame> {
    let mut frames = Vec::new();
    let mut sent = Vec::new();
    for t in (from_us..to_us).step_by(100) {
        frames.clear();
        if bench_on(t) {
            bench.tick(t, &mut frames);
        }
        for f in &frames {
            tcu.on_rx(t, f);
        }
        tcu.tick(t, |f| sent.push(f));
    }
    sent
}

fn decode_status(frames: &[Frame]) -> Option<TcuStatus> {
    frames
        .iter()
        .filter_map(|f| TcuStatus::decode(f).ok())
        .map(|d| d.value)
        .next_back()
}

#[test]
fn waits_for_the_bench_then_runs_in_first_gear() {
    let codec = codec();
    let mut tcu = CanTcu::new(codec.clone(), calibration(), CanTcuConfig::default()).unwrap();
    let mut bench = ScriptedBench::new(codec, &FaultConfig::default());
    // No bench yet: no step, no frame.
    let sent = run(&mut bench, &mut tcu, 0, 50_000, |_| false);
    assert!(sent.is_empty(), "a TCU without inputs sends nothing");
    assert_eq!(tcu.link(), BenchLink::Waiting);
    assert_eq!(tcu.counts().steps, 0);

    run(&mut bench, &mut tcu, 50_000, 300_000, |_| true);
    assert_eq!(tcu.link(), BenchLink::Ok);
    let i = tcu.inputs();
    assert!((i.engine_speed_rad_s - 1800.0 * RAD_S_PER_RPM).abs() < 0.1);
    assert_eq!(i.sync[0].engaged_gear, 1);
    assert!((i.pedal - 0.3).abs() < 0.005);
    assert_eq!(i.lever, DriverLever::Drive);
    // About one step per ms of the 250 ms with the bench there.
    let steps = tcu.counts().steps;
    assert!((240..=260).contains(&steps), "{steps} steps");
    let out = tcu.outputs();
    assert_ne!(out.phase, ShiftPhase::Safe);
    assert_eq!(out.sync[0].target_gear, 1);
}

#[test]
fn silent_bench_gives_safe_state_and_recovery_restarts() {
    let codec = codec();
    let cfg = CanTcuConfig::default();
    let recovery_us = (cfg.recovery_ms * 1000.0) as u64;
    let mut tcu = CanTcu::new(codec.clone(), calibration(), cfg).unwrap();
    let mut bench = ScriptedBench::new(codec.clone(), &FaultConfig::default());
    run(&mut bench, &mut tcu, 0, 500_000, |_| true);
    assert_eq!(tcu.link(), BenchLink::Ok);
    assert!(tcu.health().is_healthy());

    // The bench stops at 0.5 s.
    let sent = run(&mut bench, &mut tcu, 500_000, 600_000, |_| false);
    assert_eq!(tcu.link(), BenchLink::Lost);
    assert!(tcu.health().is_silent());
    let out = *tcu.outputs();
    assert_eq!(out.phase, ShiftPhase::Safe);
    assert_eq!(out.clutch_force_cmd_n, [0.0, 0.0]);
    assert!(out.sync.iter().all(|s| s.target_gear == 0));
    assert_eq!(out.torque_reduction_nm, 0.0);
    let status = decode_status(&sent).expect("the TCU keeps sending its status");
    assert!(status.tcu_fault_bus_rx);
    assert_eq!(ShiftPhase::from(status.tcu_shift_phase), ShiftPhase::Safe);
    // What goes on the bus is the safe command, too.
    let cmd = sent
        .iter()
        .rev()
        .find_map(|f| TcuClutchCmd::decode(f).ok())
        .map(|d| {
            [
                d.value.clutch1_force_target_n,
                d.value.clutch2_force_target_n,
            ]
        })
        .expect("clutch command sent");
    assert_eq!(cmd, [0.0, 0.0]);

    // Back at 0.6 s: Recovering, and Ok only after recovery_ms of good frames.
    let back_us = 600_000;
    run(
        &mut bench,
        &mut tcu,
        back_us,
        back_us + recovery_us / 2,
        |_| true,
    );
    assert_eq!(tcu.link(), BenchLink::Recovering);
    assert_eq!(tcu.outputs().phase, ShiftPhase::Safe);
    let sent = run(
        &mut bench,
        &mut tcu,
        back_us + recovery_us / 2,
        back_us + recovery_us + 50_000,
        |_| true,
    );
    assert_eq!(tcu.link(), BenchLink::Ok);
    assert_ne!(tcu.outputs().phase, ShiftPhase::Safe);
    assert_eq!(tcu.outputs().faults & faults::BENCH_SILENT, 0);
    let status = decode_status(&sent).unwrap();
    assert!(!status.tcu_fault_bus_rx);
    let c = tcu.counts();
    assert_eq!((c.lost_events, c.recoveries), (1, 1));
    assert!(
        c.time_lost_s > 0.1 && c.time_lost_s < 0.4,
        "{}",
        c.time_lost_s
    );
}

#[test]
fn crc_corruption_on_one_message_is_noticed_and_never_applied() {
    let codec = codec();
    let faults = FaultConfig {
        faults: vec![FaultSpec {
            message: "BENCH_TransSpeeds".into(),
            start_s: 0.3,
            end_s: 0.4,
            fault: FaultKind::CrcCorrupt,
        }],
    };
    let mut tcu = CanTcu::new(codec.clone(), calibration(), CanTcuConfig::default()).unwrap();
    let mut bench = ScriptedBench::new(codec, &faults);
    run(&mut bench, &mut tcu, 0, 300_000, |_| true);
    assert_eq!(tcu.link(), BenchLink::Ok);
    // Inside the window the speeds change, but their frames are corrupt.
    bench.values.engine_rpm = 3000.0;
    run(&mut bench, &mut tcu, 300_000, 330_000, |_| true);
    assert!(tcu.health().is_corrupt());
    assert_eq!(tcu.link(), BenchLink::Lost);
    let w = tcu.inputs().input_shaft_speed_rad_s[0];
    assert!(
        (w - 1800.0 * RAD_S_PER_RPM).abs() < 0.1,
        "the corrupt frames' 3000 rpm must not be applied, got {} rpm",
        rpm_from_rad_s(w)
    );
    let s = tcu.summary();
    let ts = s
        .supervision
        .messages
        .iter()
        .find(|m| m.message == "BENCH_TransSpeeds")
        .unwrap();
    assert!(ts.counts.crc_errors >= 5, "{:?}", ts.counts);
    assert!(s.counts.frames_rejected >= 5);
    // After the window the TCU comes back.
    run(&mut bench, &mut tcu, 330_000, 800_000, |_| true);
    assert_eq!(tcu.link(), BenchLink::Ok);
    assert!((tcu.inputs().input_shaft_speed_rad_s[0] - 3000.0 * RAD_S_PER_RPM).abs() < 0.1);
}

#[test]
fn repeated_and_invalid_frames_are_not_applied() {
    let codec = codec();
    let mut tcu = CanTcu::new(codec.clone(), calibration(), CanTcuConfig::default()).unwrap();
    let mut bench = ScriptedBench::new(codec.clone(), &FaultConfig::default());
    run(&mut bench, &mut tcu, 0, 100_000, |_| true);

    // A driver frame with lever M, then the same counter again with lever R: stale.
    let driver = |lever| BenchDriver {
        selector_lever: lever,
        ..BenchDriver::default()
    };
    let counter = 5;
    tcu.on_rx(100_000, &driver(SelectorLever::M).encode(counter));
    tcu.on_rx(100_100, &driver(SelectorLever::R).encode(counter));
    assert_eq!(tcu.inputs().lever, DriverLever::Manual);
    assert_eq!(tcu.counts().frames_stale, 1);

    // A valid CRC around a lever value the table does not name (7).
    let mut p = codec.payload(codec.message(BenchDriver::NAME).unwrap().handle());
    driver(SelectorLever::R).fill(&mut p);
    let lever = codec
        .message("BENCH_Driver")
        .unwrap()
        .signal("SelectorLever")
        .unwrap();
    let _ = codec.set_raw(&mut p, lever, 7);
    tcu.on_rx(100_200, &codec.seal(&p, counter + 1));
    assert_eq!(tcu.inputs().lever, DriverLever::Manual);
    assert_eq!(tcu.counts().frames_invalid, 1);

    // A frame of the TCU's own messages (an echo) changes nothing.
    let before = *tcu.inputs();
    tcu.on_rx(100_300, &TcuSyncCmd::default().encode(0));
    assert_eq!(*tcu.inputs(), before);
}

#[test]
fn a_releasing_synchroniser_is_understood() {
    let codec = codec();
    let mut tcu = CanTcu::new(codec.clone(), calibration(), CanTcuConfig::default()).unwrap();
    let mut bench = ScriptedBench::new(codec, &FaultConfig::default());
    bench.values.odd_state = SyncState::Releasing;
    run(&mut bench, &mut tcu, 0, 100_000, |_| true);
    assert_eq!(tcu.counts().frames_invalid, 0, "Releasing is in the table");
    assert!(tcu.seen & 0b100 != 0, "BENCH_SyncFb applied");
    assert!(!tcu.inputs().sync[0].synchronising);
    assert_eq!(tcu.inputs().sync[0].engaged_gear, 1);
    bench.values.odd_state = SyncState::Synchronising;
    run(&mut bench, &mut tcu, 100_000, 150_000, |_| true);
    assert!(tcu.inputs().sync[0].synchronising);
}

#[test]
fn a_dbc_that_does_not_match_the_built_frames_is_refused() {
    let text = dct_signals::DEFAULT_DBC.replace(
        "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|10000] \"rpm\"",
        "SG_ EngineSpeed : 16|16@1+ (0.25,0) [0|10000] \"rad/s\"",
    );
    assert_ne!(text, dct_signals::DEFAULT_DBC, "the test edits the DBC");
    let codec = Arc::new(Codec::from_dbc_str(&text).expect("still a valid DBC"));
    let err = CanTcu::new(codec, calibration(), CanTcuConfig::default())
        .err()
        .expect("refused");
    assert!(err.to_string().contains("EngineSpeed: unit"), "{err}");
}

#[test]
fn bad_configs_are_refused() {
    let codec = codec();
    let cfg = CanTcuConfig {
        cycle_us: 0,
        ..CanTcuConfig::default()
    };
    assert!(CanTcu::new(codec.clone(), calibration(), cfg).is_err());
    let cfg = CanTcuConfig {
        faults: FaultConfig {
            faults: vec![FaultSpec {
                message: "BENCH_Engine".into(),
                start_s: 0.0,
                end_s: 1.0,
                fault: FaultKind::Drop,
            }],
        },
        ..CanTcuConfig::default()
    };
    let err = CanTcu::new(codec, calibration(), cfg).err().unwrap();
    assert!(err.to_string().contains("not transmitted by TCU"), "{err}");
}

#[test]
fn silent_from_drops_every_tcu_frame_from_then_on() {
    let codec = codec();
    let faults = silent_from(&codec, 0.2);
    // Every cyclic message; the virtual-time step frame keeps the protocol going.
    assert_eq!(
        faults.faults.len(),
        codec
            .messages_sent_by(NODE_TCU)
            .filter(|m| m.def().cycle_time_ms.is_some())
            .count()
    );
    assert!(faults.faults.iter().all(|f| f.message != "TCU_StepDone"));
    let cfg = CanTcuConfig {
        faults,
        ..CanTcuConfig::default()
    };
    let mut tcu = CanTcu::new(codec.clone(), calibration(), cfg).unwrap();
    let mut bench = ScriptedBench::new(codec, &FaultConfig::default());
    let before = run(&mut bench, &mut tcu, 0, 200_000, |_| true);
    assert!(before.len() > 100);
    let after = run(&mut bench, &mut tcu, 200_000, 400_000, |_| true);
    assert!(after.is_empty(), "{} frames sent while silent", after.len());
    assert_eq!(tcu.link(), BenchLink::Ok, "the TCU still hears the bench");
}

#[test]
fn the_node_runs_on_a_hand_driven_clock() {
    use super::node::{run_node_on, NodeOptions};
    use dct_can::{Clock, ManualClock, VirtualBus};
    use std::sync::atomic::AtomicBool;
    // Every wait of the node jumps this clock: 50 ms of TCU time at time scale 2 take no
    // wall time at all, and the report's times are exactly the clock's.
    let clock = ManualClock::new(1_000_000_000);
    let shared: Arc<dyn dct_can::Clock> = Arc::new(clock.clone());
    let bus = VirtualBus::with_clock("vbus", shared.clone());
    let node: Arc<dyn dct_can::Bus> = Arc::new(bus.node(64));
    let tcu = CanTcu::new(codec(), calibration(), CanTcuConfig::default()).unwrap();
    let opts = NodeOptions {
        time_scale: 2.0,
        duration_s: Some(0.05),
        ..NodeOptions::default()
    };
    let report = run_node_on(shared, node, tcu, &opts, None, &AtomicBool::new(false)).unwrap();
    assert!(
        (0.0499..0.0502).contains(&report.tcu_time_s),
        "{}",
        report.tcu_time_s
    );
    assert!(
        (report.wall_s - 2.0 * report.tcu_time_s).abs() < 1e-3,
        "{report:?}"
    );
    assert!(
        clock.now_ns() >= 1_100_000_000,
        "the node's waits moved the clock"
    );
}

mod sil;
