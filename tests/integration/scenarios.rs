//! The shipped scenarios: every one loads; each scenario with faults or criteria gives its expected verdicts in
//! junit.xml, through the `dct-bench` binary (`sim` in lockstep where no bus is needed,
//! `run` on the virtual bus with the built-in TCU otherwise), and the exit code follows.

use dct_scenario::{Scenario, ScenarioFaults};
use std::path::{Path, PathBuf};
use std::process::Command;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs")
}

fn scenario_path(name: &str) -> PathBuf {
    configs().join("scenarios").join(format!("{name}.toml"))
}

/// Runs `dct-bench ARGS`; gives the exit code, stdout and the run's junit.xml.
fn bench(args: &[&str], out: &Path) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("dct-bench starts");
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let junit = std::fs::read_to_string(out.join("junit.xml")).unwrap_or_default();
    (o.status.code().unwrap_or(-1), stdout, junit)
}

fn sim(name: &str, out: &Path) -> (i32, String, String) {
    sim_path(&scenario_path(name), out)
}

fn sim_path(p: &Path, out: &Path) -> (i32, String, String) {
    bench(
        &[
            "sim",
            p.to_str().expect("utf-8 path"),
            "--quiet",
            "--series-every",
            "100",
        ],
        out,
    )
}

/// A bus run in virtual time (`--clock virtual`): the built-in TCU on the in-process virtual
/// bus, stepped by the bench, fault windows and supervision on simulated time. Deterministic
/// whatever the load of the machine (in real time these runs turned into bench faults when
/// the shared cores stalled the sim thread); the real-time path has its own tests in
/// tests/integration/realtime.rs and tests/integration/bench_fault.rs.
fn run(path: &Path, out: &Path) -> (i32, String, String) {
    bench(
        &[
            "run",
            path.to_str().expect("utf-8 path"),
            "--clock",
            "virtual",
            "--no-plots",
            "--quiet",
        ],
        out,
    )
}

/// The `<testcase>` element of criterion `name` in `junit`.
fn case<'a>(junit: &'a str, name: &str) -> &'a str {
    let start = junit
        .find(&format!("name=\"{}\"", name.replace('\'', "&apos;")))
        .unwrap_or_else(|| panic!("no case `{name}` in\n{junit}"));
    let rest = &junit[start..];
    // Up to the next case (or the end of the suite).
    let end = rest
        .find("<testcase")
        .or_else(|| rest.find("</testsuite"))
        .unwrap_or(rest.len());
    &rest[..end]
}

fn passed(junit: &str, name: &str) -> bool {
    let c = case(junit, name);
    !c.contains("<failure") && !c.contains("<skipped")
}

fn failed(junit: &str, name: &str) -> bool {
    case(junit, name).contains("<failure")
}

fn skipped(junit: &str, name: &str) -> bool {
    case(junit, name).contains("<skipped")
}

#[test]
fn every_shipped_scenario_loads_with_its_faults() {
    let mut n = 0;
    for e in std::fs::read_dir(configs().join("scenarios")).expect("scenario dir") {
        let p = e.expect("dir entry").path();
        if p.extension().is_some_and(|x| x == "toml") {
            Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
            ScenarioFaults::load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 9, "only {n} scenarios shipped");
    let silent = ScenarioFaults::load(&scenario_path("tcu_silent_mid_shift")).expect("faults");
    assert_eq!(silent.tcu_silent_from_s, Some(1.95));
    let e2e = ScenarioFaults::load(&scenario_path("e2e_faults")).expect("faults");
    assert_eq!(e2e.bench.len(), 2);
}

#[test]
fn launch_from_rest_passes_in_lockstep() {
    let d = tempfile::tempdir().expect("temp dir");
    let (code, out, junit) = sim("launch_from_rest", d.path());
    assert_eq!(code, 0, "{out}");
    assert!(passed(&junit, "moving off: at least 2nd within 4 s"));
    assert!(passed(&junit, "clutch heat at most 12 kJ per shift"));
    // Lockstep has no bus: the safe-state criterion is skipped, not passed.
    assert!(skipped(&junit, "no safe state"), "{junit}");
    assert!(console_says(&out, "SKIP", "no safe state"), "{out}");
    let v = read_json(&d.path().join("verdicts.json"));
    assert_eq!(v.as_array().map(Vec::len), Some(6));
}

#[test]
fn paddle_up_down_shifts_on_the_presses() {
    let d = tempfile::tempdir().expect("temp dir");
    let (code, out, junit) = sim("paddle_up_down", d.path());
    assert_eq!(code, 0, "{out}");
    assert!(passed(&junit, "reaches 3rd on the paddles"), "{junit}");
    let s = read_json(&d.path().join("summary.json"));
    let shifts: Vec<(u64, u64)> = s["shifts"]
        .as_array()
        .expect("shifts")
        .iter()
        .map(|x| {
            (
                x["from"].as_u64().unwrap_or(0),
                x["to"].as_u64().unwrap_or(0),
            )
        })
        .collect();
    assert_eq!(shifts, vec![(1, 2), (2, 3), (3, 2)], "{out}");
}

#[test]
fn kickdown_shifts_down_on_the_floored_pedal() {
    let d = tempfile::tempdir().expect("temp dir");
    let (code, out, junit) = sim("kickdown", d.path());
    assert_eq!(code, 0, "{out}");
    assert!(passed(&junit, "back in 2nd after the kickdown"), "{junit}");
    assert!(
        out.contains("shift 2->1 3.5"),
        "no kickdown right after 3.5 s:\n{out}"
    );
}

#[test]
fn bus_criteria_are_skipped_in_lockstep() {
    let d = tempfile::tempdir().expect("temp dir");
    let (code, out, junit) = sim("tcu_silent_mid_shift", d.path());
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("not injected in lockstep"), "{out}");
    assert!(
        skipped(&junit, "the bench reaches its safe state"),
        "{junit}"
    );
}

#[test]
fn a_silent_tcu_mid_shift_takes_the_bench_to_its_safe_state() {
    let d = tempfile::tempdir().expect("temp dir");
    let (code, out, junit) = run(&scenario_path("tcu_silent_mid_shift"), d.path());
    assert_eq!(code, 0, "{out}");
    assert!(
        passed(&junit, "the bench reaches its safe state"),
        "{junit}"
    );
    assert!(out.contains("SAFE STATE from tick"), "{out}");
    // "Mid-shift": the safe state comes during the 1-2 crossing, both clutches working.
    let s = read_json(&d.path().join("summary.json"));
    let tick = s
        .pointer("/watchdog/safe_state_tick")
        .and_then(|t| t.as_u64())
        .expect("safe_state_tick");
    let rate_hz = s["rate_hz"].as_f64().expect("rate_hz");
    let t_s = tick as f64 / rate_hz;
    let phases = s
        .pointer("/phases")
        .and_then(|p| p.as_array())
        .expect("phases");
    let during = phases
        .iter()
        .find(|p| {
            let t0 = p["t0_s"].as_f64().unwrap_or(f64::NAN);
            let t1 = p["t1_s"].as_f64().unwrap_or(f64::NAN);
            t0 <= t_s && t_s < t1
        })
        .and_then(|p| p["name"].as_str())
        .unwrap_or("none");
    assert_eq!(during, "crossing 1-2", "safe state at {t_s} s: {phases:?}");
}

/// The console has a verdict line `OUTCOME  NAME: ...`.
fn console_says(out: &str, outcome: &str, name: &str) -> bool {
    out.lines().any(|l| {
        l.trim_start()
            .strip_prefix(outcome)
            .is_some_and(|rest| rest.trim_start().starts_with(&format!("{name}:")))
    })
}

#[test]
fn kickdown_without_the_kickdown_fails_instead_of_passing_on_nothing() {
    let d = tempfile::tempdir().expect("temp dir");
    let p = edited_copy(d.path(), "kickdown", |t| {
        t.replace(
            "pedal = [[0.0, 0.4], [3.5, 0.4], [3.55, 1.0]]",
            "pedal = [[0.0, 0.4]]",
        )
    });
    let out_dir = d.path().join("run");
    let (code, out, junit) = sim_path(&p, &out_dir);
    assert_eq!(code, 1, "{out}");
    assert!(failed(&junit, "shifts 1-2, 2-1, 1-2"), "{junit}");
    assert!(console_says(&out, "FAIL", "shifts 1-2, 2-1, 1-2"), "{out}");
    assert!(out.contains("shifts 1-2; expected 1-2, 2-1, 1-2"), "{out}");
}

/// A JSON file a run wrote.
fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A copy of a shipped scenario in `dir` (with the files it names), edited by `edit`.
fn edited_copy(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let sc = dir.join("scenarios");
    std::fs::create_dir_all(&sc).expect("mkdir");
    for f in ["dct_paper.toml", "tcu_reference.toml"] {
        std::fs::copy(configs().join(f), dir.join(f)).expect("copy config");
    }
    let text = std::fs::read_to_string(scenario_path(name)).expect("read scenario");
    let p = sc.join(format!("{name}.toml"));
    std::fs::write(&p, edit(text)).expect("write scenario");
    p
}

#[test]
fn without_the_silence_the_safe_state_criterion_fails_and_the_run_exits_1() {
    let d = tempfile::tempdir().expect("temp dir");
    let p = edited_copy(d.path(), "tcu_silent_mid_shift", |t| {
        t.replace("tcu_silent_from_s = 1.95", "")
    });
    let out_dir = d.path().join("run");
    let (code, out, junit) = run(&p, &out_dir);
    assert_eq!(code, 1, "{out}");
    assert!(
        failed(&junit, "the bench reaches its safe state"),
        "{junit}"
    );
    assert!(
        console_says(&out, "FAIL", "the bench reaches its safe state"),
        "{out}"
    );
}

#[test]
fn e2e_faults_on_the_bench_frames_are_noticed_by_the_tcu() {
    let d = tempfile::tempdir().expect("temp dir");
    let (code, out, junit) = run(&scenario_path("e2e_faults"), d.path());
    assert_eq!(code, 0, "{out}");
    assert!(
        passed(&junit, "the TCU notices the corrupted bench frames"),
        "{junit}"
    );
    assert!(
        passed(&junit, "no E2E errors on the TCU's frames"),
        "{junit}"
    );
}

#[test]
fn without_the_faults_the_tcu_notices_nothing_and_the_verdict_fails() {
    let d = tempfile::tempdir().expect("temp dir");
    let p = edited_copy(d.path(), "e2e_faults", |t| {
        let cut = t.find("[[faults.bench]]").unwrap_or(t.len());
        let rest = t.find("[rattle]").unwrap_or(t.len());
        format!("{}{}", &t[..cut], &t[rest..])
    });
    assert!(ScenarioFaults::load(&p).expect("faults").is_empty());
    let out_dir = d.path().join("run");
    let (code, out, junit) = run(&p, &out_dir);
    assert_eq!(code, 1, "{out}");
    assert!(
        failed(&junit, "the TCU notices the corrupted bench frames"),
        "{junit}"
    );
    assert!(
        passed(&junit, "no E2E errors on the TCU's frames"),
        "{junit}"
    );
}
