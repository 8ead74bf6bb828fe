//! The node stepped in virtual time by a scripted bench on the virtual bus: the bench's
//! frames of 10 ticks of 100 µs per 1 ms step, then `BENCH_TimeSync`.

use std::sync::atomic::AtomicBool;
use std::thread;
use std::time::Duration;

use dct_can::{Bus, VirtualBus};
use dct_sil::scripted::ScriptedBench as StepBench;
use dct_sil::SilConfig;

use super::*;
use crate::can_tcu::sil_node::{run_sil_node, SilOutcome};

const WAIT: Duration = Duration::from_secs(10);

/// Runs `steps` steps of 1 ms; `then_final`: end with the final TimeSync, else go silent.
fn bench_script(bus: Arc<dyn Bus>, steps: u16, then_final: bool) -> Vec<(usize, f64)> {
    let codec = codec();
    let mut values = ScriptedBench::new(codec, &FaultConfig::default());
    let mut bench = StepBench::new(bus);
    bench.wait_ready(WAIT).unwrap();
    let mut answers = Vec::new();
    let mut frames = Vec::new();
    for k in 0..steps {
        let start_us = u64::from(k) * 1000;
        frames.clear();
        for t in (start_us..start_us + 1000).step_by(100) {
            values.tick(t, &mut frames);
        }
        for f in &frames {
            bench.send(f).unwrap();
        }
        bench.time_sync(k, start_us + 1000, false).unwrap();
        let a = bench.wait_step_done(WAIT).unwrap();
        assert_eq!(a.done.step_done_step, f64::from(k));
        answers.push((a.frames.len(), a.done.step_done_frames));
    }
    if then_final {
        bench
            .time_sync(steps, u64::from(steps) * 1000 + 1000, true)
            .unwrap();
    } else {
        thread::sleep(Duration::from_millis(600));
    }
    answers
}

fn sil_config() -> SilConfig {
    SilConfig {
        bench_timeout_wall_s: 0.3,
        ..SilConfig::default()
    }
}

#[test]
fn the_node_runs_on_the_bench_steps_and_ends_on_final() {
    let bus = VirtualBus::new("vsil");
    let bench_node: Arc<dyn Bus> = Arc::new(bus.node(4096));
    let script = thread::spawn(move || bench_script(bench_node, 300, true));
    let tcu = CanTcu::new(codec(), calibration(), CanTcuConfig::default()).unwrap();
    let stop = AtomicBool::new(false);
    let report = run_sil_node(Arc::new(bus.node(4096)), tcu, &sil_config(), None, &stop);
    let answers = script.join().unwrap();
    assert_eq!(report.outcome, SilOutcome::Final, "{:?}", report.error);
    assert_eq!(report.tcu.link, BenchLink::Ok);
    assert_eq!(report.sil.steps, 300);
    // The final TimeSync's time, as the script sends it.
    assert!(
        (report.tcu_time_s - 0.301).abs() < 1e-9,
        "{}",
        report.tcu_time_s
    );
    // One logic step per 1 ms step once every bench message has arrived (BENCH_Driver's
    // 20 ms period is the longest wait).
    let steps = report.tcu.counts.steps;
    assert!((270..=300).contains(&steps), "{steps} logic steps");
    assert_eq!(report.late_steps, 0);
    for (k, (seen, said)) in answers.iter().enumerate() {
        assert_eq!(
            *seen as f64, *said,
            "step {k}: StepDoneFrames matches what came"
        );
    }
    let sent: usize = answers.iter().map(|a| a.0).sum();
    assert_eq!(sent as u64, report.sil.frames_sent);
    // 2 ms clutch, 5 ms synchroniser, 10 ms torque commands and the status: about 0.8 to
    // 0.9 frames per ms of running logic.
    let per_ms = sent as f64 / steps as f64;
    assert!(
        (0.7..=1.0).contains(&per_ms),
        "{sent} TCU frames in {steps} ms"
    );
    assert_eq!(report.tcu.counts.frames_rejected, 0);
    assert_eq!(
        report.tcu.counts.lost_events, 0,
        "no timeout on simulated time"
    );
}

#[test]
fn a_bench_that_goes_silent_ends_the_run_as_bench_gone() {
    let bus = VirtualBus::new("vsil");
    let bench_node: Arc<dyn Bus> = Arc::new(bus.node(4096));
    let script = thread::spawn(move || bench_script(bench_node, 50, false));
    let tcu = CanTcu::new(codec(), calibration(), CanTcuConfig::default()).unwrap();
    let stop = AtomicBool::new(false);
    let report = run_sil_node(Arc::new(bus.node(4096)), tcu, &sil_config(), None, &stop);
    script.join().unwrap();
    assert_eq!(report.outcome, SilOutcome::BenchGone);
    let error = report.error.unwrap_or_default();
    assert!(
        error.contains("last step 49 at simulated time 50000 us"),
        "{error}"
    );
    assert_eq!(report.sil.steps, 50);
}
