//! The `dct-tcu` node against a paced bench in process on threads, and the binary's errors for
//! a missing interface and bad arguments or configs. (dct-tcu as a process over vcan0, stopped
//! by SIGTERM, is tests/integration/vcan_e2e.rs's wall-clock smoke test.)

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_bench::frames::{BenchFrames, BenchState, BenchStatus, CommandSource};
use dct_can::{Bus, FaultConfig, SupervisionConfig, VirtualBus};
use dct_tcu::can_tcu::node::{run_node, NodeOptions};
use dct_tcu::can_tcu::{CanTcu, CanTcuConfig};

use crate::common;
use common::{codec, driveline, root, scenario};

/// What a bench paced on the wall clock saw of the TCU.
struct PacedBench {
    live_ticks: u64,
    max_gear: u8,
    summary: dct_bench::frames::BenchFramesSummary,
    link: dct_can::LinkReport,
}

/// The bench on its own link threads over `bus`, simulated time = wall time / `time_scale`,
/// runup_a for `run_s` simulated seconds.
fn paced_bench(bus: Arc<dyn Bus>, time_scale: f64, run_s: f64) -> PacedBench {
    let scenario = scenario("runup_a.toml");
    let (mut plant, _) = driveline(&scenario);
    let codec = codec();
    let clock: Arc<dyn dct_can::Clock> = Arc::new(dct_can::SystemClock::new());
    let (port, link) = dct_can::link::start(
        bus,
        codec.clone(),
        clock,
        &dct_can::LinkConfig::default(),
        None,
    )
    .expect("link threads");
    // Long timeouts: on a busy machine the test is about the plumbing, not the timing.
    let supervision = SupervisionConfig {
        timeout_cycles: 20.0,
        ..SupervisionConfig::default()
    };
    let mut bench = BenchFrames::new(codec, FaultConfig::default(), supervision).unwrap();
    let dt_us = 100u64;
    let end_us = (run_s * 1e6) as u64;
    let start = Instant::now();
    let (mut k, mut live_ticks, mut max_gear) = (0u64, 0u64, 0u8);
    while k * dt_us < end_us {
        let due_us = (start.elapsed().as_secs_f64() * 1e6 / time_scale) as u64;
        while k * dt_us <= due_us.min(end_us) {
            let t = k * dt_us;
            while let Some(rx) = port.try_recv() {
                bench.on_rx(t, &rx.frame);
            }
            let cmds = bench.commands(t);
            live_ticks += u64::from(cmds.source == CommandSource::Live);
            if let Some(s) = cmds.tcu {
                max_gear = max_gear.max(s.current_gear);
            }
            let d = scenario.driver.sample(t as f64 * 1e-6);
            let o = plant.step(&cmds.plant_inputs(&d), dt_us as f64 * 1e-6);
            let status = BenchStatus {
                sim_time_s: t as f64 * 1e-6,
                deadline_misses: 0,
                state: BenchState::Running,
            };
            bench.transmit(t, o, &d, &status, |f| {
                port.try_send(f);
            });
            k += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    PacedBench {
        live_ticks,
        max_gear,
        summary: bench.summary(),
        link: link.stop(),
    }
}

#[test]
fn the_tcu_node_runs_in_process_on_threads() {
    // The bench on this thread, the TCU node (`run_node`, what `dct-tcu` runs) on its own.
    let time_scale = 4.0;
    let run_s = 1.2;
    let (_, tcu_cfg) = driveline(&scenario("runup_a.toml"));
    let bus = VirtualBus::new("vbus-rt");
    let bench_node: Arc<dyn Bus> = Arc::new(bus.node(4096));
    let tcu_node: Arc<dyn Bus> = Arc::new(bus.node(4096));
    let tcu = CanTcu::new(codec(), tcu_cfg, CanTcuConfig::default()).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let opts = NodeOptions {
        time_scale,
        duration_s: Some(run_s + 0.5),
        ..NodeOptions::default()
    };
    let log = Arc::new(std::sync::Mutex::new(Vec::<u8>::new()));
    let (stop2, log_writer) = (stop.clone(), SharedLog(log.clone()));
    let node = std::thread::spawn(move || {
        run_node(tcu_node, tcu, &opts, Some(Box::new(log_writer)), &stop2)
    });
    let bench = paced_bench(bench_node, time_scale, run_s);
    stop.store(true, Ordering::Release);
    let report = node.join().expect("node thread").expect("node ran");
    eprintln!(
        "node: {:.3} s TCU time, {} steps, {} frames applied, link {:?}; bench live {} ticks",
        report.tcu_time_s,
        report.tcu.counts.steps,
        report.tcu.counts.frames_applied,
        report.tcu.link,
        bench.live_ticks
    );
    assert!(report.tcu.counts.steps > 100, "{:?}", report.tcu.counts);
    assert!(report.tcu.counts.frames_applied > 100);
    assert_eq!(report.tcu.counts.frames_rejected, 0);
    assert!(
        report.link.counts.tx_frames > 100,
        "{:?}",
        report.link.counts
    );
    assert!(bench.link.counts.rx_frames > 100, "{:?}", bench.link.counts);
    assert_eq!(bench.summary.rx.rejected, 0);
    assert!(
        bench.live_ticks > 1000,
        "the bench ran on the TCU's commands"
    );
    assert!(bench.max_gear >= 1, "the TCU reported a gear");
    // Both directions went to the node's candump log.
    let text = String::from_utf8(log.lock().unwrap().clone()).expect("ASCII log");
    assert!(
        text.lines().any(|l| l.contains(" vbus-rt 100#")),
        "TCU_ClutchCmd logged"
    );
    assert!(
        text.lines().any(|l| l.contains(" vbus-rt 108#")),
        "BENCH_TransSpeeds logged"
    );
}

/// A `Write` into a shared buffer, for the node's candump log.
struct SharedLog(Arc<std::sync::Mutex<Vec<u8>>>);

impl std::io::Write for SharedLog {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .map_err(|_| std::io::Error::other("poisoned"))?
            .extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn dct_tcu(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_dct-tcu"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("dct-tcu starts")
}

#[test]
fn dct_tcu_reports_a_missing_interface_clearly() {
    let out = dct_tcu(&["--iface", "dctnosuch0", "--duration-s", "1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("cannot open CAN interface dctnosuch0"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn dct_tcu_refuses_bad_arguments_and_configs() {
    let out = dct_tcu(&["--iface", "vcan0", "--time-scale", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--time-scale"));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("tcu.toml");
    std::fs::write(&bad, "strategy = \"a\"\ntop_gear = 9\n").unwrap();
    let out = dct_tcu(&["--iface", "vcan0", "--config", bad.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("tcu.toml"), "{stderr}");
    let out = dct_tcu(&["--iface", "vcan0", "--strategy", "c"]);
    assert_eq!(out.status.code(), Some(2));
    let out = dct_tcu(&["--iface", "vcan0", "--silent-from-s", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    let faults = dir.path().join("faults.toml");
    std::fs::write(
        &faults,
        "[[faults]]\nmessage = \"BENCH_Engine\"\nstart_s = 0\nend_s = 1\nfault = \"drop\"\n",
    )
    .unwrap();
    let out = dct_tcu(&["--iface", "vcan0", "--faults", faults.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not transmitted by TCU"), "{stderr}");
}
