//! End to end over SocketCAN: `dct-bench run --iface vcan0` and `dct-tcu --iface vcan0` as
//! two separate processes; the verdicts in junit.xml and the run's `candump -L` log (both
//! directions' IDs) are checked. Needs a vcan0 interface: `scripts/test-all` runs these in
//! the qemu VM (docs/vcan-vm.md), with `DCT_IN_VM=1` (the bench then relaxes its timing
//! verdicts and says so) and `DCT_TIME_SCALE` (40: TCG runs floating point ~40x slower).
//!
//! Without vcan0 the tests print `SKIPPED: ...` and fail, unless `DCT_ALLOW_NO_VCAN=1`.
//!
//! `vcan_full_runup_a_and_b_reach_4th_and_rattle_as_in_lockstep` is the paper's run-up over
//! the bus: the full 10 s run-up with strategy (a), then (b), each must shift 1-2, 2-3, 3-4 as
//! in lockstep and end in 4th (bench and TCU), pass every criterion, never enter the safe
//! state and never have dct-tcu time out on the bench's frames before the run ends; then each
//! run's rattle impact energy (Σ over the phases of rattle_index_w × duration, the figure
//! tests/paper_results.rs prints) must be within a factor of 2 of the same scenario's lockstep
//! run. Rattle is chaotic: a real-time run's frames arrive a tick or two later than in
//! lockstep, so the figures differ run to run (natively, run-up (a): lockstep 3.56 J, real
//! time 4.09 J; (b): 3.87 J, 3.37 J). With the final-drive inertias of Table A1 the two
//! strategies rattle alike over the run-up, so (b) < (a) is no longer something to assert.
//!
//! Wall time: ~8.4 min per run-up at DCT_TIME_SCALE=50 (test-all's), ~17 min for the test;
//! ~7 min per run-up at 40. Lower scales do not hold: the bench lags in bursts in the nearly
//! saturated VM, by more than the TCU's 6 ms x scale timeout, and dct-tcu drops to its safe state (scale 20: lag up to 1.9 s, 4
//! link losses, final gear 6 instead of 4); at 40 run-up (a) was right in 2 of 4 runs, at 50
//! (a) and (b) in 1 of 1 each (lag 226 / 212 ms, timeout 300 ms; the test 1013 s). docs/vcan-vm.md has the figures; a failure says
//! by how much the bench lagged.
//! By hand: `scripts/vcan-vm/nextest -p dct-bench -- --run-ignored only -E 'test(/vcan_full/)'`.

use dct_bench::summary::RunSummary;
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
    // The upshifts up to `min_gear` are the events of the shortened run.
    let shifts: Vec<String> = (1..min_gear)
        .map(|g| format!("\"{g}-{}\"", g + 1))
        .collect();
    let text = text.replace(
        "sequence = [\"1-2\", \"2-3\", \"3-4\"]",
        &format!("sequence = [{}]", shifts.join(", ")),
    );
    assert!(
        text.contains(&format!("name = \"reaches gear {min_gear}\""))
            && text.contains(&format!("sequence = [{}]", shifts.join(", "))),
        "the run-up's gear or shift-sequence criterion has changed: update this test"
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

/// What one full run-up over vcan0 showed.
struct RunUp {
    strategy: &'static str,
    wall_s: f64,
    /// Σ rattle_index_w × duration over all phases (J): the figure tests/paper_results.rs prints.
    rattle_energy_j: f64,
    /// The same scenario's lockstep run (J).
    lockstep_rattle_energy_j: f64,
    /// The same over the shift phases only (synchronising, preselect, crossing, inertia).
    shift_rattle_energy_j: f64,
    max_lag_ms: f64,
}

/// The lockstep run of the scenario file `sc` (the same plant, TCU and driver).
fn lockstep_summary(sc: &Path) -> RunSummary {
    let scenario = dct_scenario::Scenario::load(sc).unwrap_or_else(|e| panic!("{e}"));
    dct_bench::lockstep::run_driveline(&scenario, false, &mut |_| {})
        .unwrap_or_else(|e| panic!("{e}"))
        .summary
}

/// Rattle impact energy of the phases `keep` selects: Σ rattle_index_w × (t1 − t0), J.
fn rattle_energy(s: &RunSummary, keep: impl Fn(&str) -> bool) -> f64 {
    s.phases
        .iter()
        .filter(|p| keep(&p.kind))
        .map(|p| p.rattle_index_w * (p.t1_s - p.t0_s))
        .sum()
}

/// The paper's 10 s run-up with strategy `strategy`, bench and dct-tcu over vcan0: it must
/// be the lockstep run's shift sequence (1-2, 2-3, 3-4, ending in 4th in the bench and in the
/// TCU), with every criterion passed, no safe state and no TCU timeout on the bench's frames.
fn full_runup(strategy: &'static str) -> RunUp {
    let d = tempfile::tempdir().expect("temp dir");
    let sc = runup(d.path(), strategy, 10.0, 4);
    let t0 = std::time::Instant::now();
    let (code, stdout, out) = bench_against_tcu(d.path(), &sc, strategy);
    let wall_s = t0.elapsed().as_secs_f64();
    let junit = std::fs::read_to_string(out.join("junit.xml")).expect("junit.xml");
    assert!(junit.contains("name=\"reaches gear 4\""), "{junit}");
    assert!(
        !junit.contains("<failure"),
        "({strategy}) a criterion failed over {IFACE}:\n{junit}"
    );
    assert_eq!(code, 0, "({strategy}) {stdout}");
    check_candump(&out);
    check_timing_relaxed_in_vm(&stdout, &junit);

    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    let s: RunSummary = serde_json::from_str(&text).expect("summary.json parses");
    let raw: serde_json::Value = serde_json::from_str(&text).expect("summary.json parses");
    let shifts: Vec<(u8, u8)> = s.shifts.iter().map(|x| (x.from, x.to)).collect();
    assert_eq!(
        shifts,
        [(1, 2), (2, 3), (3, 4)],
        "({strategy}) the lockstep run-up's shifts"
    );
    assert_eq!(s.final_gear, 4, "({strategy}) the bench ends in 4th");
    let wd = raw
        .get("watchdog")
        .expect("summary.json has a watchdog section");
    assert_eq!(
        wd.pointer("/stop_reason/kind").and_then(|k| k.as_str()),
        Some("completed"),
        "({strategy}) {wd}"
    );
    assert!(
        wd.get("safe_state_tick").is_some_and(|t| t.is_null()),
        "({strategy}) the bench's watchdog entered the safe state: {wd}"
    );
    let timing: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("timing.json")).expect("timing.json"),
    )
    .expect("timing.json parses");
    let max_lag_ms = timing
        .get("max_lag_us")
        .and_then(|x| x.as_f64())
        .unwrap_or(f64::NAN)
        / 1e3;

    let tcu: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("tcu.json")).expect("tcu.json"),
    )
    .expect("tcu.json parses");
    assert_eq!(
        tcu.pointer("/tcu/final_gear").and_then(|g| g.as_u64()),
        Some(4),
        "({strategy}) dct-tcu ends in 4th: {tcu}"
    );
    // The bench stops sending when its run ends, before dct-tcu gets SIGTERM: that last
    // timeout is the end of the run. Any other one is the TCU losing the bench mid-run.
    let lost = tcu
        .pointer("/tcu/counts/lost_events")
        .and_then(|g| g.as_u64())
        .expect("tcu.json has counts.lost_events");
    let lost_at_end = tcu.pointer("/tcu/link").and_then(|l| l.as_str()) == Some("lost");
    let lost_mid_run = lost.saturating_sub(u64::from(lost_at_end));
    // The shortest receive timeout of the TCU's supervision (BENCH_ClutchFb's), simulated ms.
    let timeout_ms = tcu
        .pointer("/tcu/supervision/messages")
        .and_then(|m| m.as_array())
        .into_iter()
        .flatten()
        .filter_map(|m| m.get("timeout_ms").and_then(|t| t.as_f64()))
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "({strategy}) dct-tcu: {lost} link loss(es), {} at the end of the run; bench lag max {max_lag_ms:.0} ms wall (the TCU's shortest timeout: {timeout_ms} ms x {} = {:.0} ms wall)",
        u64::from(lost_at_end),
        time_scale(),
        timeout_ms * time_scale()
    );
    assert_eq!(
        lost_mid_run,
        0,
        "({strategy}) dct-tcu timed out on the bench's frames mid-run (the bench lagged by up to {max_lag_ms:.0} ms of wall time; a larger DCT_TIME_SCALE?): {}",
        tcu.pointer("/tcu/counts").unwrap_or(&tcu)
    );
    let shift_phase = |k: &str| matches!(k, "synchronising" | "preselect" | "crossing" | "inertia");
    let r = RunUp {
        strategy,
        wall_s,
        rattle_energy_j: rattle_energy(&s, |_| true),
        lockstep_rattle_energy_j: rattle_energy(&lockstep_summary(&sc), |_| true),
        shift_rattle_energy_j: rattle_energy(&s, shift_phase),
        max_lag_ms,
    };
    r.print();
    r
}

impl RunUp {
    fn print(&self) {
        eprintln!(
            "run-up ({}) over {IFACE}: {:.0} s wall at time scale {}, bench lag max {:.0} ms; rattle impact energy {:.2} J, in the shift phases {:.2} J",
            self.strategy,
            self.wall_s,
            time_scale(),
            self.max_lag_ms,
            self.rattle_energy_j,
            self.shift_rattle_energy_j
        );
    }
}

/// The paper's run-up over SocketCAN, as in lockstep: strategy (a), then (b), each a full
/// 10 s run-up to 4th with dct-tcu as a separate process, rattling as its lockstep run does.
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_full_runup_a_and_b_reach_4th_and_rattle_as_in_lockstep() {
    if !vcan_available() {
        return;
    }
    let runs = [full_runup("a"), full_runup("b")];
    for r in &runs {
        r.print();
    }
    let [a, b] = &runs;
    eprintln!(
        "rattle impact energy over the run-up (Σ phase rattle_index_w × duration, as tests/paper_results.rs): (a) {:.2} J (lockstep {:.2}), (b) {:.2} J (lockstep {:.2})",
        a.rattle_energy_j, a.lockstep_rattle_energy_j, b.rattle_energy_j, b.lockstep_rattle_energy_j
    );
    for r in &runs {
        assert!(
            r.rattle_energy_j > 0.0,
            "({}) the run-up rattles (lockstep {:.2} J); 0 J with meshes listed as rattling means dct-bench run wrote rattle_index_w = 0 in every phase (its PhaseTracker without the meshes' equivalent masses)",
            r.strategy,
            r.lockstep_rattle_energy_j
        );
        let ratio = r.rattle_energy_j / r.lockstep_rattle_energy_j;
        assert!(
            (0.5..=2.0).contains(&ratio),
            "({}) rattle impact energy over {IFACE} {:.2} J against {:.2} J in lockstep (ratio {ratio:.2}, allowed 0.5..2)",
            r.strategy,
            r.rattle_energy_j,
            r.lockstep_rattle_energy_j
        );
    }
}

/// `dct-bench run --clock virtual` against `dct-tcu --clock virtual` over vcan0: stepped in
/// simulated time, the 1-2 shift as in the lockstep run, both processes end on the bench's
/// final step. Needs the bench side of virtual time (`dct-bench run --clock virtual`).
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_virtual_time_bench_and_dct_tcu_shift_to_2nd() {
    if !vcan_available() {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    let sc = runup(d.path(), "a", 3.0, 2);
    let tcu = Command::new(env!("CARGO_BIN_EXE_dct-tcu"))
        .args(["--iface", IFACE, "--strategy", "a", "--clock", "virtual"])
        .arg("--config")
        .arg(configs().join("tcu_reference.toml"))
        .arg("--report")
        .arg(d.path().join("tcu.json"))
        .spawn()
        .expect("dct-tcu starts");
    let out = d.path().join("out");
    let o = bench_virtual(&sc, &out);
    let tcu_status = tcu.wait_with_output().expect("dct-tcu ends").status;
    let stdout = String::from_utf8_lossy(&o.stdout);
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let junit = std::fs::read_to_string(out.join("junit.xml")).expect("junit.xml");
    assert!(!junit.contains("<failure"), "{junit}");
    assert_eq!(o.status.code(), Some(0), "{stdout}");
    assert!(tcu_status.success(), "dct-tcu ends 0 on the final step");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("tcu.json")).expect("tcu.json"),
    )
    .expect("tcu.json parses");
    assert_eq!(report["outcome"], "final", "{report}");
    assert_eq!(report["tcu"]["counts"]["lost_events"], 0, "{report}");
    assert!(report["tcu"]["final_gear"].as_u64() >= Some(2), "{report}");
}

/// The C example TCU (examples/c-tcu, built with make) as its own process against
/// `dct-bench run --clock virtual` over vcan0: it answers every step and ends 0 on the final
/// one. It commands the clutches only, so the bench's criteria are not judged here.
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_virtual_time_c_example_tcu_runs_to_the_final_step() {
    if !vcan_available() {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    let exe = d.path().join("c-tcu");
    let made = Command::new("make")
        .arg("-C")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/c-tcu"))
        .arg(format!("OUT={}", exe.display()))
        .status()
        .expect("make runs");
    assert!(made.success(), "make of examples/c-tcu");
    let sc = runup(d.path(), "a", 0.5, 1);
    let tcu = Command::new(&exe)
        .args([IFACE, "20000"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("the C TCU starts");
    let out = d.path().join("out");
    let o = bench_virtual(&sc, &out);
    let t = tcu.wait_with_output().expect("the C TCU ends");
    let tcu_out = String::from_utf8_lossy(&t.stdout);
    eprintln!("{}\n{tcu_out}", String::from_utf8_lossy(&o.stdout));
    assert!(t.status.success(), "{tcu_out}");
    let steps: u64 = tcu_out
        .split("c-tcu: ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(
        (495..=505).contains(&steps),
        "0.5 s of 1 ms steps: {tcu_out}"
    );
}

/// `dct-bench run SCENARIO --clock virtual` over vcan0 into `out`.
fn bench_virtual(sc: &Path, out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .arg("run")
        .arg(sc)
        .args(["--iface", IFACE, "--clock", "virtual"])
        .args(["--no-rt", "--no-plots", "--quiet"])
        .arg("--out")
        .arg(out)
        .output()
        .expect("dct-bench starts")
}
