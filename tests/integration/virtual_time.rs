//! `dct-bench run --clock virtual`: the bench as time master of the step protocol
//! (docs/bus.md, "Virtual time"). Repeatability with the built-in TCU in process, replay of
//! a virtual-time run, and every protocol fault with a scripted TCU peer on the in-process
//! virtual bus. Nothing here asserts a speed: the benchmark is examples/bench_virtual_time.rs.

use crate::common;

use common::sil::read;
use dct_bench::realtime::{self, RealtimeOptions};
use dct_bench::replay;
use dct_bench::virtual_time::protocol::{self, Answer};
use dct_bench::virtual_time::{
    self as vt, SilPeer, StepError, VirtualOptions, VirtualRun, VirtualTcu,
};
use dct_can::{Bus, VirtualNode};
use dct_rt::RtShared;
use dct_scenario::Scenario;
use dct_signals::Frame;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn scenario(name: &str) -> Scenario {
    let p: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench-configs/scenarios")
        .join(format!("{name}.toml"));
    Scenario::load(&p).unwrap()
}

fn run_with(
    dir: &Path,
    s: &Scenario,
    duration_s: f64,
    tcu: VirtualTcu,
    timeout: Duration,
) -> VirtualRun {
    let opts = VirtualOptions {
        base: RealtimeOptions {
            out: dir.to_path_buf(),
            duration_s: Some(duration_s),
            live_status: false,
            unprivileged: true,
            plots: false,
            ..RealtimeOptions::default()
        },
        step_timeout: timeout,
    };
    let rt = realtime::rt_config_for(s, realtime::bench_rt_defaults(), &opts.base);
    vt::run(
        s,
        &rt,
        &opts,
        tcu,
        replay::bench_frames_for,
        RtShared::new(),
    )
    .unwrap()
}

fn builtin(s: &Scenario, silent_from_s: Option<f64>) -> VirtualTcu {
    let tcu = realtime::builtin_can_tcu(s, 1.0, silent_from_s).unwrap();
    VirtualTcu::InProcess(vt::builtin_peer(
        tcu,
        Duration::from_secs(30),
        dct_rt::RtConfig::default().virtual_poll(),
    ))
}

#[test]
fn two_in_process_runs_of_the_runup_are_identical_and_replay() {
    let s = scenario("runup_a");
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ra = run_with(
        a.path(),
        &s,
        2.0,
        builtin(&s, None),
        Duration::from_secs(30),
    );
    let rb = run_with(
        b.path(),
        &s,
        2.0,
        builtin(&s, None),
        Duration::from_secs(30),
    );
    for r in [&ra, &rb] {
        assert!(r.error.is_none(), "{:?}", r.error);
        let step = r.summary.step.as_ref().unwrap();
        assert_eq!(step.steps, 2000);
        assert_eq!(step.ticks, 20_000);
        assert!(
            step.tcu_frames > 1500,
            "the TCU sent {} frames",
            step.tcu_frames
        );
        assert!(r.summary.journal.frames > 1500);
    }
    // Per-tick digests (the journal) and both directions of the bus, bit for bit.
    // (Apart from the Ready frames: their number is wall-timed, docs/bus.md.)
    common::sil::assert_same_run(a.path(), b.path());
    let ca = read(a.path(), "candump.log");
    assert!(ca.lines().count() > 4000);
    // Stamped with simulated time: the last line is within the run's 2 s.
    let last = dct_can::candump::parse_line(ca.lines().last().unwrap()).unwrap();
    assert!(last.timestamp_ns <= 2_001_000_000, "{}", last.timestamp_ns);
    for f in ["summary.json", "step.json", "config.json", "series.csv"] {
        assert!(a.path().join(f).exists(), "{f}");
    }
    assert!(
        !a.path().join("timing.json").exists(),
        "no timing report in virtual time"
    );
    let o = replay::replay_run_dir(a.path(), replay::bench_frames_for).unwrap();
    assert_eq!(o.ticks, 20_000);
    assert!(
        o.first_mismatch.is_none(),
        "{:?}",
        o.first_mismatch.map(|m| m.tick)
    );
}

#[test]
fn a_tcu_falling_silent_mid_shift_reproduces_exactly() {
    let s = scenario("tcu_silent_mid_shift");
    let faults = dct_scenario::ScenarioFaults::load(&s.source).unwrap();
    let from = faults
        .tcu_silent_from_s
        .expect("the scenario silences the TCU");
    let end = from + 0.3;
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ra = run_with(
        a.path(),
        &s,
        end,
        builtin(&s, Some(from)),
        Duration::from_secs(30),
    );
    let rb = run_with(
        b.path(),
        &s,
        end,
        builtin(&s, Some(from)),
        Duration::from_secs(30),
    );
    assert!(ra.error.is_none() && rb.error.is_none());
    // The bench's supervision saw the silence on simulated time and took the safe state.
    let tick = ra
        .summary
        .watchdog
        .safe_state_tick
        .expect("safe state entered");
    let t_s = tick as f64 / s.rate_hz;
    assert!(
        t_s > from && t_s < from + 0.1,
        "safe state at {t_s} s, silent from {from} s"
    );
    assert_eq!(
        ra.summary.watchdog.safe_state_tick,
        rb.summary.watchdog.safe_state_tick
    );
    common::sil::assert_same_run(a.path(), b.path());
}

/// The bench's frame faults (a CRC corruption window, then a frozen alive counter) fall on
/// the same ticks in virtual time every run: two runs of the shipped e2e_faults scenario step
/// alike, frame for frame, and the TCU notices the faults both times.
#[test]
fn bench_frame_faults_reproduce_exactly_in_virtual_time() {
    let d = tempfile::tempdir().unwrap();
    let sc = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/e2e_faults.toml");
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    for out in [&a, &b] {
        let o = common::sil::bench(&sc, out, None);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(0), "{stdout}");
        let verdicts: serde_json::Value =
            serde_json::from_str(&read(out, "verdicts.json")).unwrap();
        let noticed = verdicts
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["kind"] == "min_tcu_detected_faults")
            .expect("the scenario judges the TCU's fault detection");
        assert_eq!(noticed["outcome"], "pass", "{noticed}");
        assert!(noticed["measured"].as_f64() >= Some(1.0), "{noticed}");
        assert!(
            out.join("faults.json").exists(),
            "the faults are kept with the run"
        );
    }
    common::sil::assert_same_run(&a, &b);
}

/// A scripted TCU: Ready, then for each TimeSync(k) the frames `answer(k, counter)` gives
/// (the counter is the peer's alive counter, advanced by the script); ends on SilFinal.
fn scripted(answer: impl Fn(u16, &mut u8) -> Vec<Frame> + Send + 'static) -> VirtualTcu {
    VirtualTcu::InProcess(scripted_peer(answer))
}

fn scripted_peer(answer: impl Fn(u16, &mut u8) -> Vec<Frame> + Send + 'static) -> SilPeer {
    Box::new(move |node: VirtualNode| {
        let mut counter = 0u8;
        node.send(&protocol::step_done(Answer::Ready, counter))
            .map_err(|e| e.to_string())?;
        counter += 1;
        loop {
            let Some(rx) = node
                .recv(Duration::from_secs(30))
                .map_err(|e| e.to_string())?
            else {
                return Err("the bench is gone".into());
            };
            if !protocol::is_time_sync(&rx.frame) {
                continue;
            }
            let sync = protocol::decode_time_sync(&rx.frame).map_err(|e| e.to_string())?;
            if sync.last {
                return Ok(None);
            }
            for f in answer(sync.step, &mut counter) {
                node.send(&f).map_err(|e| e.to_string())?;
            }
        }
    })
}

fn done(step: u16, frames: u16, counter: &mut u8) -> Frame {
    let f = protocol::step_done(Answer::Done { step, frames }, *counter);
    *counter = (*counter + 1) & 0x0F;
    f
}

/// Some TCU frame (TCU_Status's identifier, contents irrelevant here).
fn tcu_frame() -> Frame {
    Frame::new(dct_messages::TcuStatus::ID, false, false, &[0; 8]).unwrap()
}

fn scripted_run(duration_s: f64, tcu: VirtualTcu) -> (tempfile::TempDir, VirtualRun) {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("runup_a");
    let r = run_with(dir.path(), &s, duration_s, tcu, Duration::from_millis(300));
    for f in [
        "summary.json",
        "step.json",
        "journal.txt",
        "candump.log",
        "config.json",
    ] {
        assert!(dir.path().join(f).exists(), "{f} not written");
    }
    (dir, r)
}

/// The in-process TCU's startup wait is the step timeout: it must start once the bench is
/// set up (its journal and candump log open), not before, or a VM that stretches the
/// bench's setup to seconds leaves it waiting out its timeout before step 0 (seen in CI:
/// 97 Ready frames, then no answer to TimeSync(0)).
#[test]
fn the_in_process_tcu_starts_once_the_bench_is_set_up() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("candump.log");
    let was_set_up = std::sync::Arc::new(std::sync::Mutex::new(None));
    let seen = was_set_up.clone();
    let inner = scripted_peer(|k, c| vec![done(k, 0, c)]);
    let peer: SilPeer = Box::new(move |node: VirtualNode| {
        *seen.lock().unwrap() = Some(log.exists());
        inner(node)
    });
    let s = scenario("runup_a");
    let r = run_with(
        dir.path(),
        &s,
        0.01,
        VirtualTcu::InProcess(peer),
        Duration::from_secs(5),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(*was_set_up.lock().unwrap(), Some(true));
}

#[test]
fn a_tcu_that_never_answers_stops_the_run_naming_the_step() {
    let started = Instant::now();
    let (dir, r) = scripted_run(
        0.05,
        scripted(|k, c| if k < 3 { vec![done(k, 0, c)] } else { vec![] }),
    );
    assert!(started.elapsed() < Duration::from_secs(20), "no hang");
    match r.error {
        Some(StepError::NoAnswer {
            step: 3,
            sim_time_s,
            ref last_frames,
            ..
        }) => {
            assert!((sim_time_s - 0.004).abs() < 1e-9, "{sim_time_s}");
            assert!(
                last_frames.iter().any(|f| f.contains("0x7F0")),
                "{last_frames:?}"
            );
        }
        ref other => panic!("{other:?}"),
    }
    let msg = r.error.as_ref().unwrap().to_string();
    assert!(
        msg.contains("did not answer") && msg.contains("step 3"),
        "{msg}"
    );
    let step = read(dir.path(), "step.json");
    assert!(step.contains("no_answer"), "{step}");
    assert_eq!(
        r.summary.journal.ticks, 40,
        "the ticks of steps 0..=3 are journaled"
    );
}

#[test]
fn a_tcu_that_answers_the_wrong_step_is_a_protocol_error() {
    let (_d, r) = scripted_run(
        0.05,
        scripted(|k, c| vec![done(if k == 4 { 9 } else { k }, 0, c)]),
    );
    match r.error {
        Some(StepError::WrongStep {
            expected: 4,
            got: 9,
            sim_time_s,
        }) => {
            assert!((sim_time_s - 0.005).abs() < 1e-9, "{sim_time_s}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_duplicate_answer_is_ignored_and_counted() {
    let (_d, r) = scripted_run(
        0.02,
        scripted(|k, c| {
            let mut v = vec![done(k, 0, c)];
            if k == 5 {
                v.push(done(k, 0, c));
            }
            v
        }),
    );
    assert!(r.error.is_none(), "{:?}", r.error);
    let step = r.summary.step.unwrap();
    assert_eq!(
        (step.steps, step.duplicates_ignored, step.counter_errors),
        (20, 1, 0)
    );
}

#[test]
fn a_step_done_with_a_bad_crc_is_fatal_and_named() {
    let (_d, r) = scripted_run(
        0.02,
        scripted(|k, c| {
            let mut f = done(k, 0, c);
            if k == 2 {
                f.data_mut()[0] ^= 0x5A;
            }
            vec![f]
        }),
    );
    match &r.error {
        Some(StepError::BadStepDone {
            step: 2,
            why,
            frame,
        }) => {
            assert!(why.contains("CRC"), "{why}");
            assert!(frame.starts_with("7F1#"), "{frame}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn counter_errors_are_counted_and_judged_as_e2e_errors() {
    // The counter never advances after step 0.
    let (_d, r) = scripted_run(0.01, scripted(|k, _| vec![done(k, 0, &mut 5)]));
    assert!(r.error.is_none(), "{:?}", r.error);
    let facts = dct_bench::verdicts::bus_run_facts(&r.summary, 0, None);
    let step = r.summary.step.unwrap();
    // Ready's counter is not checked (every Ready is the same frame repeated); step 0's 5
    // starts the StepDone sequence, then 5 is repeated nine times.
    assert_eq!(step.counter_errors, 9);
    assert!(facts.e2e_errors >= 9);
}

#[test]
fn a_frame_after_step_done_is_a_protocol_error() {
    let (_d, r) = scripted_run(
        0.02,
        scripted(|k, c| {
            let mut v = vec![done(k, 0, c)];
            if k == 3 {
                v.push(tcu_frame());
            }
            v
        }),
    );
    // Seen before TimeSync(4) (after StepDone(3)), or, when it came late, counted into step 4.
    match r.error {
        Some(StepError::FrameAfterStepDone { step: 3, .. })
        | Some(StepError::FrameCount {
            step: 4,
            expected: 0,
            seen: 1,
        }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_frame_count_mismatch_names_what_was_expected_and_seen() {
    let (_d, r) = scripted_run(0.02, scripted(|k, c| vec![tcu_frame(), done(k, 2, c)]));
    assert_eq!(
        r.error,
        Some(StepError::FrameCount {
            step: 0,
            expected: 2,
            seen: 1
        })
    );
    let msg = r.error.unwrap().to_string();
    assert!(
        msg.contains("says 2 frames") && msg.contains("received 1"),
        "{msg}"
    );
}

/// The full 10 s run-ups (a) and (b) in virtual time, built-in TCU in process: the lockstep
/// run's shifts, and its rattle impact energy within a factor of 2 (the TCU's frames arrive
/// one 1 ms step later than in lockstep, and rattle is chaotic). The same runs over vcan0
/// (tests/integration/vcan_e2e.rs, in the VM) step exactly as these (the journals are compared there).
#[test]
fn virtual_time_runups_shift_and_rattle_as_in_lockstep() {
    for name in ["runup_a", "runup_b"] {
        let s = scenario(name);
        let d = tempfile::tempdir().unwrap();
        let r = run_with(
            d.path(),
            &s,
            10.0,
            builtin(&s, None),
            Duration::from_secs(30),
        );
        assert!(r.error.is_none(), "{name}: {:?}", r.error);
        let lockstep = dct_bench::lockstep::run_driveline(&s, false, &mut |_| {})
            .unwrap()
            .summary;
        let shifts = |v: &[dct_bench::summary::ShiftRecord]| -> Vec<(u8, u8)> {
            v.iter().map(|x| (x.from, x.to)).collect()
        };
        assert_eq!(
            shifts(&r.summary.run.shifts),
            [(1, 2), (2, 3), (3, 4)],
            "{name}"
        );
        assert_eq!(
            shifts(&r.summary.run.shifts),
            shifts(&lockstep.shifts),
            "{name}"
        );
        let (e, e_lockstep) = (r.summary.run.rattle_energy_j(), lockstep.rattle_energy_j());
        eprintln!(
            "{name}: rattle impact energy {e:.2} J in virtual time, {e_lockstep:.2} J in lockstep"
        );
        assert!(e > 0.0, "{name}");
        let ratio = e / e_lockstep;
        assert!(
            (0.5..=2.0).contains(&ratio),
            "{name}: {e:.2} J in virtual time against {e_lockstep:.2} J in lockstep (ratio {ratio:.2}, allowed 0.5..2)"
        );
    }
}
