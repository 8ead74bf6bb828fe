//! End to end over SocketCAN: `dct-bench run --iface vcanN` and `dct-tcu --iface vcanN` as
//! two separate processes; the verdicts in junit.xml and the run's `candump -L` log (both
//! directions' IDs) are checked. Needs vcan0..vcan4: `scripts/test-all` runs these in the
//! qemu VM (docs/vcan-vm.md). Without them the tests print `SKIPPED: ...` and fail, unless
//! `DCT_ALLOW_NO_VCAN=1`.
//!
//! - `vcan_bench_and_dct_tcu_processes_shift_to_2nd`: the one wall-clock run, a smoke test of
//!   the real-time path (launch and the 1-2 shift), at `DCT_TIME_SCALE` (50 in the VM: TCG
//!   runs floating point ~37x slower) with `DCT_IN_VM=1` (timing verdicts relaxed, and said);
//!   dct-tcu is then stopped by SIGTERM and must exit 0 with its report. It runs alone in the
//!   VM (.config/nextest.toml).
//! - `vcan_virtual_time_*` run in virtual time (docs/bus.md, "Virtual time"): no time scale,
//!   no wall clock on the simulation path, so a loaded VM cannot corrupt the run; each on an
//!   interface of its own, two at a time.
//!   - `vcan_virtual_time_runs_repeat_and_step_as_in_process`: two runs of strategy (b) over
//!     vcan3 give the same journal (every tick's digest) and candump log, and both equal the
//!     same run with the built-in TCU on the in-process virtual bus.
//!   - `vcan_virtual_time_full_runup_a_reaches_4th` (vcan1): the paper's 10 s run-up with
//!     strategy (a): it shifts 1-2, 2-3, 3-4, ends in 4th (bench and TCU), passes every
//!     criterion, never enters the safe state, never loses the bench, and rattles (Σ over the
//!     phases of rattle_index_w × duration, printed). That the same run rattles as in lockstep
//!     is checked on the host (tests/integration/virtual_time.rs), for (b) too.
//!
//!   Strategy (b)'s full run-up is not repeated over vcan: the determinism test shows its
//!   steps over vcan are the in-process run's, tick for tick, and the host runs the whole
//!   in-process (b). Over vcan it cost the VM phase about 100 s of CI's wall time.
//!   - `vcan_virtual_time_c_example_tcu_runs_to_the_final_step`: the C example TCU (vcan4).
//!
//! By hand: `scripts/vcan-vm/nextest -p dct-bench --test integration -- --run-ignored only -E 'test(/^vcan_e2e::/)'`.

use crate::common;

use common::child;
use common::sil::{self, configs, runup};
use dct_bench::summary::RunSummary;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Each test's own interface: scripts/test-all runs the vcan tests two at a time in the VM (a
/// virtual-time pair of processes steps one at a time, so two pairs fill its two vCPUs), and
/// two pairs on one interface would see each other's frames. The VM has vcan0..vcan4; the
/// wall-clock test runs alone (.config/nextest.toml), dct-can's exchange test uses vcan0.
const WALL_IFACE: &str = "vcan0";
const RUNUP_A_IFACE: &str = "vcan1";
const REPEAT_IFACE: &str = "vcan3";
const C_EXAMPLE_IFACE: &str = "vcan4";
/// The bench's IDs (BENCH_ClutchFb, BENCH_TransSpeeds, BENCH_Engine) and the TCU's
/// (TCU_ClutchCmd, TCU_SyncCmd, TCU_Status) that must both be in the log.
const BENCH_IDS: [&str; 3] = ["101", "108", "120"];
const TCU_IDS: [&str; 3] = ["100", "110", "280"];

/// false (after a loud SKIPPED line) when `iface` is missing and the opt-out is set; panics
/// when it is missing without it.
fn vcan_available(iface: &str) -> bool {
    if Path::new("/sys/class/net").join(iface).exists() {
        return true;
    }
    let why = format!(
        "no {iface} interface on this kernel (run by scripts/test-all in the vcan VM: scripts/vcan-vm/nextest -p dct-bench -- --run-ignored only -E 'test(/vcan/)')"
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

/// dct-tcu on the wall clock as a child process; stopped by SIGTERM ([`Tcu::stop`]), or
/// killed when a failed test drops it.
struct Tcu(Option<Child>);

impl Tcu {
    /// SIGTERM: dct-tcu must stop cleanly and write its report; its exit code (None when it
    /// had to be killed after 30 s).
    fn stop(mut self) -> Option<i32> {
        let mut process = self.0.take()?;
        child::signal(&process, "TERM");
        child::wait_or_kill(&mut process, std::time::Duration::from_secs(30))?.code()
    }
}

impl Drop for Tcu {
    fn drop(&mut self) {
        if let Some(mut process) = self.0.take() {
            child::kill_and_reap(&mut process);
        }
    }
}

fn start_tcu(dir: &Path, strategy: &str, scale: f64) -> Tcu {
    let child = Command::new(env!("CARGO_BIN_EXE_dct-tcu"))
        .args(["--iface", WALL_IFACE, "--strategy", strategy])
        .arg("--config")
        .arg(configs().join("tcu_reference.toml"))
        .args(["--time-scale", &scale.to_string()])
        .arg("--report")
        .arg(dir.join("tcu.json"))
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("dct-tcu starts");
    Tcu(Some(child))
}

/// What a wall-clock run of the bench against dct-tcu over vcan0 gave.
struct WallRun {
    bench_code: i32,
    stdout: String,
    out: PathBuf,
    /// dct-tcu's exit code on the SIGTERM sent after the bench ended.
    tcu_code: Option<i32>,
}

/// Bench and TCU over vcan0, then SIGTERM to the TCU.
fn bench_against_tcu(dir: &Path, scenario: &Path, strategy: &str) -> WallRun {
    let scale = time_scale();
    let tcu = start_tcu(dir, strategy, scale);
    let out = dir.join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .arg("run")
        .arg(scenario)
        .args(["--iface", WALL_IFACE, "--time-scale", &scale.to_string()])
        .args(["--no-rt", "--no-plots", "--quiet", "--relax-timing"])
        .arg("--out")
        .arg(&out)
        .output()
        .expect("dct-bench starts");
    let tcu_code = tcu.stop();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    WallRun {
        bench_code: o.status.code().unwrap_or(-1),
        stdout,
        out,
        tcu_code,
    }
}

fn check_candump(out: &Path, iface: &str) {
    let log = std::fs::read_to_string(out.join("candump.log")).expect("candump.log");
    for id in BENCH_IDS.iter().chain(TCU_IDS.iter()) {
        let needle = format!(" {iface} {id}#");
        assert!(
            log.lines().any(|l| l.contains(&needle)),
            "no frame with ID {id} on {iface} in candump.log ({} lines)",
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

/// The wall-clock smoke test: the real-time path over vcan0 (the only bench run here on the
/// wall clock; everything else is in virtual time). On a shared VM the bench may fall behind
/// by more than the TCU tolerates even at time scale 50; it must then say so itself. So the
/// run ends one of two ways, both checked: every criterion passed and the TCU reached 2nd
/// (exit 0), or a bench fault (exit 4) with the stretches named in summary.json and every
/// TCU criterion INVALID, never failed. Frames flow both ways in either case, and dct-tcu
/// stops cleanly on the SIGTERM sent after the bench ends (exit 0, its report written).
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_bench_and_dct_tcu_processes_shift_to_2nd() {
    if !vcan_available(WALL_IFACE) {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    // 2.5 s of the run-up: launch and the 1-2 shift (done by ~2.3 s); ~2 min of wall time
    // at scale 50.
    let sc = runup(d.path(), "a", 2.5, 2);
    let WallRun {
        bench_code: code,
        stdout,
        out,
        tcu_code,
    } = bench_against_tcu(d.path(), &sc, "a");
    // dct-tcu's wall-clock node stops cleanly on SIGTERM and writes its report.
    assert_eq!(tcu_code, Some(0), "dct-tcu's exit on SIGTERM");
    let tcu: serde_json::Value =
        serde_json::from_str(&sil::read(d.path(), "tcu.json")).expect("tcu.json parses");
    assert!(
        tcu.pointer("/tcu/counts/frames_applied")
            .and_then(|n| n.as_u64())
            > Some(100),
        "the TCU took the bench's frames: {tcu}"
    );
    let junit = std::fs::read_to_string(out.join("junit.xml")).expect("junit.xml");
    assert!(junit.contains("name=\"reaches gear 2\""), "{junit}");
    assert!(
        !junit.contains("<failure"),
        "a criterion failed over {WALL_IFACE}:\n{junit}"
    );
    check_candump(&out, WALL_IFACE);
    check_timing_relaxed_in_vm(&stdout, &junit);
    let summary: serde_json::Value =
        serde_json::from_str(&sil::read(&out, "summary.json")).expect("summary.json parses");
    let faults = summary
        .pointer("/bench_faults/episodes")
        .and_then(|e| e.as_array())
        .map_or(0, Vec::len);
    match code {
        0 => {
            assert_eq!(faults, 0, "exit 0 with bench faults: {stdout}");
            assert!(
                tcu.pointer("/tcu/final_gear").and_then(|g| g.as_u64()) >= Some(2),
                "{tcu}"
            );
        }
        4 => {
            assert!(
                faults > 0,
                "exit 4 without a bench fault in summary.json: {stdout}"
            );
            assert!(stdout.contains("BENCH FAULT"), "{stdout}");
            assert!(stdout.contains("INVALID"), "{stdout}");
            assert!(!stdout.contains("\nPASS:"), "{stdout}");
            eprintln!(
                "NOTE: the VM could not hold the pace at time scale {}: the bench reported its own fault ({faults} stretch(es), max lag {} simulated ms) and judged no TCU criterion, as it must",
                time_scale(),
                summary.pointer("/bench_faults/max_lag_ms").unwrap_or(&serde_json::Value::Null)
            );
        }
        other => panic!("exit {other}: neither PASS (0) nor a bench fault (4):\n{stdout}"),
    }
}

/// What one full run-up over vcan showed.
struct RunUp {
    strategy: &'static str,
    iface: &'static str,
    wall_s: f64,
    steps_per_s: f64,
    /// Σ rattle_index_w × duration over all phases (J): the figure tests/integration/paper_results.rs prints.
    rattle_energy_j: f64,
    /// The same over the shift phases only (synchronising, preselect, crossing, inertia).
    shift_rattle_energy_j: f64,
}

/// Rattle impact energy of the phases `keep` selects (J).
fn rattle_energy(s: &RunSummary, keep: impl Fn(&str) -> bool) -> f64 {
    s.phases
        .iter()
        .filter(|p| keep(&p.kind))
        .map(|p| p.rattle_energy_j())
        .sum()
}

/// The paper's 10 s run-up with strategy `strategy`, bench and dct-tcu over `iface` in virtual
/// time: it must be the lockstep run's shift sequence (1-2, 2-3, 3-4, ending in 4th in the
/// bench and in the TCU), with every criterion passed, no safe state and no lost bench.
fn full_runup(strategy: &'static str, iface: &'static str) -> RunUp {
    let d = tempfile::tempdir().expect("temp dir");
    let sc = runup(d.path(), strategy, 10.0, 4);
    let t0 = std::time::Instant::now();
    let p = sil::pair(d.path(), "run", &sc, iface, strategy);
    let wall_s = t0.elapsed().as_secs_f64();
    let junit = sil::read(&p.out, "junit.xml");
    assert!(junit.contains("name=\"reaches gear 4\""), "{junit}");
    assert!(
        !junit.contains("<failure"),
        "({strategy}) a criterion failed over {iface}:\n{junit}"
    );
    // Exit 0 both, and in virtual time any link loss is a fault (supervision runs on
    // simulated time).
    p.assert_passed_to_the_final_step();
    assert_eq!(
        p.tcu["tcu"]["final_gear"].as_u64(),
        Some(4),
        "({strategy}) dct-tcu ends in 4th: {}",
        p.tcu
    );
    check_candump(&p.out, iface);

    let text = sil::read(&p.out, "summary.json");
    let s: RunSummary = serde_json::from_str(&text).expect("summary.json parses");
    let shifts: Vec<(u8, u8)> = s.shifts.iter().map(|x| (x.from, x.to)).collect();
    assert_eq!(
        shifts,
        [(1, 2), (2, 3), (3, 4)],
        "({strategy}) the lockstep run-up's shifts"
    );
    assert_eq!(s.final_gear, 4, "({strategy}) the bench ends in 4th");
    let raw: serde_json::Value = serde_json::from_str(&text).expect("summary.json parses");
    assert_eq!(
        raw.pointer("/watchdog/stop_reason/kind")
            .and_then(|k| k.as_str()),
        Some("completed"),
        "({strategy}) {}",
        raw["watchdog"]
    );
    assert!(
        raw.pointer("/watchdog/safe_state_tick")
            .is_some_and(|t| t.is_null()),
        "({strategy}) the bench's watchdog entered the safe state: {}",
        raw["watchdog"]
    );
    let step = &raw["step"];
    assert_eq!(step["steps"], 10_000, "({strategy}) {step}");
    assert_eq!(step["counter_errors"], 0, "({strategy}) {step}");
    let shift_phase = |k: &str| matches!(k, "synchronising" | "preselect" | "crossing" | "inertia");
    let r = RunUp {
        strategy,
        iface,
        wall_s,
        steps_per_s: step["steps_per_s"].as_f64().unwrap_or(f64::NAN),
        rattle_energy_j: rattle_energy(&s, |_| true),
        shift_rattle_energy_j: rattle_energy(&s, shift_phase),
    };
    r.print();
    r
}

impl RunUp {
    /// Prints the figures; the run-up must rattle.
    fn check_rattles(&self) {
        self.print();
        assert!(
            self.rattle_energy_j > 0.0,
            "({}) the run-up rattles; 0 J with meshes listed as rattling means the run wrote rattle_index_w = 0 in every phase (its PhaseTracker without the meshes' equivalent masses)",
            self.strategy
        );
    }

    fn print(&self) {
        eprintln!(
            "run-up ({}) over {} in virtual time: {:.0} s wall ({:.0} steps/s); rattle impact energy {:.2} J, in the shift phases {:.2} J",
            self.strategy,
            self.iface,
            self.wall_s,
            self.steps_per_s,
            self.rattle_energy_j,
            self.shift_rattle_energy_j
        );
    }
}

/// The paper's run-up over SocketCAN in virtual time, strategy (a): a full
/// 10 s run-up to 4th with dct-tcu as a separate process. That it rattles as the lockstep
/// run does is checked on the host for the same virtual-time run in process
/// (tests/integration/virtual_time.rs; a lockstep run costs ~1 min of the VM's emulated floating
/// point), and that the vcan run steps exactly as the in-process one by
/// `vcan_virtual_time_runs_repeat_and_step_as_in_process`.
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_virtual_time_full_runup_a_reaches_4th() {
    if vcan_available(RUNUP_A_IFACE) {
        full_runup("a", RUNUP_A_IFACE).check_rattles();
    }
}

/// Determinism over a real CAN socket: `dct-bench run --clock virtual` against `dct-tcu
/// --clock virtual` over vcan3, twice, then the same scenario with the built-in TCU on the
/// in-process virtual bus. All three journals (every TCU frame applied at its tick, every
/// tick's digest) and candump logs (simulated-time stamps; the wall-timed Ready frames left
/// out) are identical. The first 3 s of run-up (b): the launch, the 1-2 shift and the 3rd
/// gear preselected while running in 2nd, every criterion passed.
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_virtual_time_runs_repeat_and_step_as_in_process() {
    if !vcan_available(REPEAT_IFACE) {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    let sc = runup(d.path(), "b", 3.0, 2);
    let runs = ["first", "second"].map(|name| sil::pair(d.path(), name, &sc, REPEAT_IFACE, "b"));
    for p in &runs {
        p.assert_passed_to_the_final_step();
        check_candump(&p.out, REPEAT_IFACE);
    }
    sil::assert_same_run(&runs[0].out, &runs[1].out);
    runs[0].assert_same_as_in_process(&sc, d.path());
}

/// The C example TCU (examples/c-tcu, built with make) as its own process against
/// `dct-bench run --clock virtual` over vcan4: it answers every step and ends 0 on the final
/// one, and so does the bench. It commands the clutches only, so the run-up's criteria are
/// left out of its scenario.
#[test]
#[ignore = "needs vcan: run by scripts/test-all in the VM"]
fn vcan_virtual_time_c_example_tcu_runs_to_the_final_step() {
    if !vcan_available(C_EXAMPLE_IFACE) {
        return;
    }
    let d = tempfile::tempdir().expect("temp dir");
    let exe = d.path().join("c-tcu");
    // `make tcu`: only cc, with the library the host's test build made (cargo under TCG
    // would take minutes). Without it, `make` builds it here too.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let lib_built = root.join("target/debug/libdct_sil_c.a").exists();
    let made = Command::new("make")
        .arg("-C")
        .arg(root.join("examples/c-tcu"))
        .args(lib_built.then_some("tcu"))
        .arg(format!("OUT={}", exe.display()))
        .status()
        .expect("make runs");
    assert!(made.success(), "make of examples/c-tcu");
    // It commands the clutches only: the run-up's criteria (gears, shifts) are not for it.
    let sc = runup(d.path(), "a", 0.5, 1);
    let text = std::fs::read_to_string(&sc).expect("read the scenario");
    let without_criteria = text.split("\n[[criteria]]").next().unwrap_or(&text);
    std::fs::write(&sc, without_criteria).expect("write the scenario");
    let tcu = Command::new(&exe)
        .args([C_EXAMPLE_IFACE, "20000"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("the C TCU starts");
    let out = d.path().join("out");
    let o = sil::bench(&sc, &out, Some(C_EXAMPLE_IFACE));
    let t = tcu.wait_with_output().expect("the C TCU ends");
    let tcu_out = String::from_utf8_lossy(&t.stdout);
    let bench_out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{bench_out}\n{tcu_out}");
    // Exit 0: the step protocol held to the final step (a scenario without criteria).
    assert_eq!(o.status.code(), Some(0), "{bench_out}");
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
