//! End to end over SocketCAN: `dct-bench run --iface vcan0` and `dct-tcu --iface vcan0` as
//! two separate processes; the verdicts in junit.xml and the run's `candump -L` log (both
//! directions' IDs) are checked. Needs a vcan0 interface: `scripts/test-all` runs these in
//! the qemu VM (docs/vcan-vm.md), with `DCT_IN_VM=1` (the bench then relaxes its timing
//! verdicts and says so) and `DCT_TIME_SCALE` (40: TCG runs floating point ~40x slower).
//!
//! Without vcan0 the tests print `SKIPPED: ...` and fail, unless `DCT_ALLOW_NO_VCAN=1`.
//! The full 10 s run-up to 4th (~7 min of wall time in the VM) is
//! `full_runup_over_socketcan_reaches_4th`, run by hand:
//! `scripts/vcan-vm/nextest -p dct-bench -- --run-ignored only -E 'test(full_runup)'`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

const IFACE: &str = "vcan0";
/// The bench's IDs (BENCH_ClutchFb, BENCH_TransSpeeds, BENCH_Engine) and the TCU's
/// (TCU_ClutchCmd, TCU_SyncCmd, TCU_Status) that must both be in the log.
const BENCH_IDS: [&str; 3] = ["101", "108", "120"];
const TCU_IDS: [&str; 3] = ["100", "110", "280"];

/// false (after a loud SKIPPED line) when vcan0 is missing and the opt-out is set; panics
/// when it is missing without it.
fn vcan_available() -> bool {
    if Path::new("/sys/class/net").join(IFACE).exists() {
        return true;
    }
    let why = format!(
        "no {IFACE} interface on this kernel (run by scripts/test-all in the vcan VM: scripts/vcan-vm/nextest -p dct-bench -- --run-ignored only -E 'test(/vcan/)')"
    );
    if std::env::var("DCT_ALLOW_NO_VCAN").is_ok_and(|v| v == "1") {
        eprintln!("SKIPPED: {why} (DCT_ALLOW_NO_VCAN=1)");
        return false;
    }
    panic!("{why}; set DCT_ALLOW_NO_VCAN=1 to skip");
}

fn time_scale() -> f64 {
    std::env::var("DCT_TIME_SCALE")
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|x| x.is_finite() && *x >= 1.0)
        .unwrap_or(1.0)
}

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs")
}

/// The run-up scenario (strategy `strategy`) cut to `duration_s`, judged on reaching
/// `min_gear`, in `dir` with the files it names.
fn runup(dir: &Path, strategy: &str, duration_s: f64, min_gear: u8) -> PathBuf {
    let sc = dir.join("scenarios");
    std::fs::create_dir_all(&sc).expect("mkdir");
    for f in ["dct_paper.toml", "tcu_reference.toml"] {
        std::fs::copy(configs().join(f), dir.join(f)).expect("copy config");
    }
    let text = std::fs::read_to_string(configs().join(format!("scenarios/runup_{strategy}.toml")))
        .expect("read the run-up");
    let text = text
        .replace("duration_s = 10.0", &format!("duration_s = {duration_s}"))
        .replace(
            "name = \"reaches 4th gear\"\nkind = \"min_gear_reached\"\nlimit = 4",
            &format!("name = \"reaches gear {min_gear}\"\nkind = \"min_gear_reached\"\nlimit = {min_gear}"),
        );
    assert!(
        text.contains(&format!("name = \"reaches gear {min_gear}\"")),
        "the run-up's gear criterion has changed: update this test"
    );
    let p = sc.join(format!("vcan_runup_{strategy}.toml"));
    std::fs::write(&p, text).expect("write scenario");
    p
}

struct Tcu(Child);

impl Drop for Tcu {
    fn drop(&mut self) {
        // SIGTERM: dct-tcu stops cleanly and writes its report; then make sure it is gone.
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .status();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        while std::time::Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_tcu(dir: &Path, strategy: &str, scale: f64) -> Tcu {
    let child = Command::new(env!("CARGO_BIN_EXE_dct-tcu"))
        .args(["--iface", IFACE, "--strategy", strategy])
        .arg("--config")
        .arg(configs().join("tcu_reference.toml"))
        .args(["--time-scale", &scale.to_string()])
        .arg("--report")
        .arg(dir.join("tcu.json"))
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("dct-tcu starts");
    Tcu(child)
}

/// Bench and TCU over vcan0; returns the bench's exit code, stdout and the run directory.
fn bench_against_tcu(dir: &Path, scenario: &Path, strategy: &str) -> (i32, String, PathBuf) {
    let scale = time_scale();
    let tcu = start_tcu(dir, strategy, scale);
    let out = dir.join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .arg("run")
        .arg(scenario)
        .args(["--iface", IFACE, "--time-scale", &scale.to_string()])
        .args(["--no-rt", "--no-plots", "--quiet", "--relax-timing"])
        .arg("--out")
        .arg(&out)
        .output()
        .expect("dct-bench starts");
    drop(tcu);
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    (o.status.code().unwrap_or(-1), stdout, out)
}

fn check_candump(out: &Path) {
    let log = std::fs::read_to_string(out.join("candump.log")).expect("candump.log");
    for id in BENCH_IDS.iter().chain(TCU_IDS.iter()) {
        let needle = format!(" {IFACE} {id}#");
        assert!(
            log.lines().any(|l| l.contains(&needle)),
            "no frame with ID {id} on {IFACE} in candump.log ({} lines)",
            log.lines().count()
        );
    }
    // Each line is `(seconds.micros) IFACE ID#DATA`, the format candump -L writes.
    let first = log.lines().next().expect("a logged frame");
    assert!(
        first.starts_with('(') && first.contains(") ") && first.contains('#'),
        "{first}"
    );
}

/// Timing verdicts must be relaxed in the VM, and the run must say so.
fn check_timing_relaxed_in_vm(stdout: &str, junit: &str) {
    if std::env::var("DCT_IN_VM").is_ok_and(|v| v == "1") {
        assert!(
            stdout.contains("timing verdicts relaxed: DCT_IN_VM=1"),
            "{stdout}"
        );
        assert!(junit.contains("timing relaxed (DCT_IN_VM=1"), "{junit}");
        eprintln!("NOTE: deadline verdicts relaxed in the VM (DCT_IN_VM=1): emulated timing");
    }
}

#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_bench_and_dct_tcu_processes_shift_to_2nd() {
    if !vcan_available() {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    // 3 s of the run-up: launch and the 1-2 shift (~2.3 s); 2 min of wall time at scale 40.
    let sc = runup(d.path(), "a", 3.0, 2);
    let (code, stdout, out) = bench_against_tcu(d.path(), &sc, "a");
    let junit = std::fs::read_to_string(out.join("junit.xml")).expect("junit.xml");
    assert!(junit.contains("name=\"reaches gear 2\""), "{junit}");
    assert!(
        !junit.contains("<failure"),
        "a criterion failed over {IFACE}:\n{junit}"
    );
    assert_eq!(code, 0, "{stdout}");
    check_candump(&out);
    check_timing_relaxed_in_vm(&stdout, &junit);
    let tcu: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("tcu.json")).expect("tcu.json"),
    )
    .expect("tcu.json parses");
    assert!(
        tcu.pointer("/tcu/final_gear").and_then(|g| g.as_u64()) >= Some(2),
        "{tcu}"
    );
}

#[test]
#[ignore = "needs vcan and ~7 min in the VM: run by hand (see the module doc)"]
fn full_runup_over_socketcan_reaches_4th() {
    if !vcan_available() {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    let sc = runup(d.path(), "a", 10.0, 4);
    let (code, stdout, out) = bench_against_tcu(d.path(), &sc, "a");
    let junit = std::fs::read_to_string(out.join("junit.xml")).expect("junit.xml");
    assert!(!junit.contains("<failure"), "{junit}");
    assert_eq!(code, 0, "{stdout}");
    check_candump(&out);
    check_timing_relaxed_in_vm(&stdout, &junit);
}
