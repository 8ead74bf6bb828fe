//! The `dct-tcu` node against a paced bench: in process on threads, as a separate process over
//! vcan0 (stopped by SIGTERM), and the binary's errors for a missing interface and bad
//! arguments or configs.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_bench::frames::{BenchFrames, BenchState, BenchStatus, CommandSource};
use dct_can::{Bus, FaultConfig, SupervisionConfig, VirtualBus};
use dct_tcu::can_tcu::node::{run_node, NodeOptions};
use dct_tcu::can_tcu::{CanTcu, CanTcuConfig};
use dct_tcu::ShiftPhase;

mod common;
use common::{codec, driveline, root, scenario};

#[global_allocator]
static GLOBAL: dct_testkit::CountingAlloc = dct_testkit::CountingAlloc;

/// What a bench paced on the wall clock saw of the TCU.
struct PacedBench {
    live_ticks: u64,
    max_gear: u8,
    saw_running: bool,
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
    let (mut k, mut live_ticks, mut max_gear, mut saw_running) = (0u64, 0u64, 0u8, false);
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
                saw_running |= s.phase == ShiftPhase::Running;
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
        saw_running,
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

/// `dct-tcu` as its own process on vcan against the bench on this process, then SIGTERM.
/// Needs a vcan interface (the VM harness in scripts/vcan-vm/ provides one): DCT_VCAN_IFACE
/// names it (default vcan0); DCT_TIME_SCALE (the VM sets 40) stretches both sides' time.
#[test]
#[ignore = "needs a vcan interface: run by the VM harness with --run-ignored only"]
fn vcan_dct_tcu_process_drives_the_bench_and_stops_on_sigterm() {
    let iface = std::env::var("DCT_VCAN_IFACE").unwrap_or_else(|_| "vcan0".into());
    let bench_bus = match dct_can::SocketCanBus::open(&iface) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("SKIPPED: no vcan interface ({iface}: {e})");
            assert!(
                std::env::var("DCT_ALLOW_NO_VCAN").is_ok_and(|v| v == "1"),
                "no vcan interface {iface}: {e}; set DCT_ALLOW_NO_VCAN=1 to accept"
            );
            return;
        }
    };
    let time_scale: f64 = std::env::var("DCT_TIME_SCALE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let in_vm = std::env::var_os("DCT_IN_VM").is_some();
    eprintln!(
        "vcan {iface}, time scale {time_scale}{}",
        if in_vm { " (in the VM)" } else { "" }
    );
    let dir = tempfile::tempdir().unwrap();
    let (dump, report) = (dir.path().join("tcu.log"), dir.path().join("tcu.json"));
    let scale = time_scale.to_string();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_dct-tcu"))
        .args(["--iface", &iface, "--time-scale", &scale, "--strategy", "a"])
        .arg("--candump")
        .arg(&dump)
        .arg("--report")
        .arg(&report)
        .current_dir(root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("dct-tcu starts");
    // Launch ends near 1.4 s simulated: the TCU is Running by 1.6 s.
    let bench = paced_bench(Arc::new(bench_bus), time_scale, 1.6);
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());
    let deadline = Instant::now() + Duration::from_secs_f64(10.0 * time_scale.max(1.0));
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("dct-tcu did not stop on SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().expect("output");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    eprintln!("dct-tcu: {stdout}{stderr}");
    assert_eq!(status.code(), Some(0), "clean stop on SIGTERM");
    assert!(stdout.contains("dct-tcu:"), "{stdout}");
    assert!(
        bench.live_ticks > 1000 && bench.saw_running,
        "the TCU drove the bench"
    );
    assert_eq!(bench.summary.rx.rejected, 0);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report written"))
            .expect("report is JSON");
    assert!(
        json["tcu"]["counts"]["frames_applied"]
            .as_u64()
            .unwrap_or(0)
            > 100
    );
    let log = std::fs::read_to_string(&dump).expect("candump written");
    let ok = |id: &str| log.lines().any(|l| l.contains(&format!(" {iface} {id}#")));
    assert!(ok("100") && ok("108"), "both directions in the candump log");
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
