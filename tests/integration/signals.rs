//! Real signals (`kill -TERM`, `kill -INT`) to the bench and to dct-tcu in the middle of a run:
//! each stops cleanly at its next tick or step, writes every report, never hangs, and the run
//! is never judged on the part that ran (exit 6, every verdict NOT JUDGED). In virtual time
//! the other side is told (the bench's final TimeSync) or names what it was left waiting for.

use crate::common;

use common::{child, sil};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// `kill -SIG pid`, which must succeed (the child is still running).
fn signal(process: &Child, sig: &str) {
    assert!(child::signal(process, sig), "kill -{sig} {}", process.id());
}

/// Waits for `child` at most `limit`; kills it and panics when it does not end.
fn wait_at_most(process: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    child::wait_or_kill(process, limit)
        .unwrap_or_else(|| panic!("{what} did not end within {limit:?}: a hang"))
}

/// Waits until `file` has bytes (the run is under way), at most 60 s, while `child` runs.
fn wait_for_bytes(file: &Path, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(file).map_or(0, |m| m.len()) == 0 {
        if let Some(s) = child.try_wait().expect("try_wait") {
            panic!("ended ({s}) before {} was written", file.display());
        }
        assert!(
            Instant::now() < deadline,
            "{} never written",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `dct-bench run` as a child, stdout and stderr piped.
fn spawn_bench(scenario: Option<&Path>, out: &Path, args: &[&str]) -> Child {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dct-bench"));
    c.arg("run");
    if let Some(s) = scenario {
        c.arg(s);
    }
    c.args(args)
        .args(["--no-rt", "--no-plots", "--quiet"])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("dct-bench starts")
}

fn output(child: Child) -> (String, String) {
    let o = child.wait_with_output().expect("output");
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    );
    eprintln!("{out}\n{err}");
    (out, err)
}

fn json(dir: &Path, f: &str) -> serde_json::Value {
    serde_json::from_str(&sil::read(dir, f)).unwrap_or_else(|e| panic!("{f}: {e}"))
}

/// A stopped run: exit 6, the STOPPED line, every verdict NOT JUDGED with the reason, none
/// PASS or FAIL, and the reports written.
fn assert_stopped_not_judged(status: ExitStatus, stdout: &str, out: &Path) {
    assert_eq!(status.code(), Some(6), "{stdout}");
    assert!(
        stdout.contains("STOPPED: stopped by SIGINT or SIGTERM at "),
        "{stdout}"
    );
    assert!(
        !stdout.contains("PASS") && !stdout.contains("FAIL"),
        "{stdout}"
    );
    let verdicts = json(out, "verdicts.json");
    let v = verdicts.as_array().expect("a list of verdicts");
    assert!(!v.is_empty(), "the scenario has criteria");
    for x in v {
        assert_eq!(x["outcome"], "not_judged", "{x}");
        assert!(
            x["reason"]
                .as_str()
                .is_some_and(|r| r.contains("SIGINT or SIGTERM")),
            "{x}"
        );
    }
    let summary = json(out, "summary.json");
    assert!(summary.is_object(), "summary.json");
}

/// dct-tcu and the bench (`bench_args` added) in virtual time over a Unix pair named after
/// `name`, on a 60 s run-up (long enough that a signal lands mid-run whatever the machine's
/// pace), once the run is under way; the TCU reports to `tcu.json` in the temp dir.
fn virtual_pair(name: &str, bench_args: &[&str]) -> (tempfile::TempDir, Child, Child, PathBuf) {
    let d = tempfile::tempdir().expect("temp dir");
    let sc = sil::runup(d.path(), "a", 60.0, 2);
    let iface = format!("unix:{name}-{}", std::process::id());
    let tcu = sil::start_tcu(&iface, "a", &d.path().join("tcu.json"));
    let out = d.path().join("run");
    let mut args = vec!["--clock", "virtual", "--iface", &iface];
    args.extend_from_slice(bench_args);
    let mut bench = spawn_bench(Some(&sc), &out, &args);
    wait_for_bytes(&out.join("candump.log"), &mut bench);
    (d, tcu, bench, out)
}

#[test]
fn sigterm_to_dct_tcu_stops_it_between_steps_and_the_bench_names_the_step_left_unanswered() {
    let (d, mut tcu, mut bench, out) = virtual_pair("sigterm-tcu", &["--step-timeout-s", "2"]);
    signal(&tcu, "TERM");
    let tcu_status = wait_at_most(&mut tcu, Duration::from_secs(30), "dct-tcu after SIGTERM");
    assert_eq!(tcu_status.code(), Some(0), "a clean stop");
    let r = json(d.path(), "tcu.json");
    assert_eq!(r["outcome"], "stopped", "{r}");
    assert!(r["sil"]["steps"].as_u64() > Some(0), "{r}");
    let bench_status = wait_at_most(&mut bench, Duration::from_secs(60), "the bench");
    let (stdout, stderr) = output(bench);
    assert_eq!(bench_status.code(), Some(5), "{stdout}{stderr}");
    assert!(
        stderr.contains("the TCU did not answer: no TCU_StepDone for step "),
        "{stderr}"
    );
    assert!(!stdout.contains("PASS"), "{stdout}");
    let step = sil::read(&out, "step.json");
    assert!(step.contains("no_answer"), "{step}");
    for f in ["summary.json", "journal.txt", "verdicts.json", "junit.xml"] {
        assert!(out.join(f).exists(), "{f} written");
    }
}

#[test]
fn sigterm_to_the_bench_in_virtual_time_stops_it_between_steps_and_ends_the_tcu() {
    let (d, mut tcu, mut bench, out) = virtual_pair("sigterm-bench", &[]);
    signal(&bench, "TERM");
    let status = wait_at_most(
        &mut bench,
        Duration::from_secs(60),
        "the bench after SIGTERM",
    );
    let (stdout, _) = output(bench);
    assert_stopped_not_judged(status, &stdout, &out);
    // The final TimeSync tells the TCU: it ends at once, as at a run's end.
    let tcu_status = wait_at_most(&mut tcu, Duration::from_secs(30), "dct-tcu");
    assert_eq!(tcu_status.code(), Some(0));
    assert_eq!(json(d.path(), "tcu.json")["outcome"], "final");
    // Nothing lost: the part that ran replays bit for bit.
    let replay = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .arg("replay")
        .arg(&out)
        .output()
        .expect("replay runs");
    let text = String::from_utf8_lossy(&replay.stdout);
    assert_eq!(replay.status.code(), Some(0), "{text}");
    assert!(text.contains("ticks match bit for bit"), "{text}");
}

#[test]
fn sigint_to_a_real_time_run_stops_it_and_judges_nothing() {
    let d = tempfile::tempdir().expect("temp dir");
    let out = d.path().join("run");
    // The embedded default: the paper's run-up with the built-in TCU, 10 s of wall time.
    let mut bench = spawn_bench(None, &out, &[]);
    wait_for_bytes(&out.join("candump.log"), &mut bench);
    signal(&bench, "INT");
    let status = wait_at_most(
        &mut bench,
        Duration::from_secs(60),
        "the bench after SIGINT",
    );
    let (stdout, _) = output(bench);
    assert_stopped_not_judged(status, &stdout, &out);
    for f in ["timing.json", "journal.txt", "junit.xml"] {
        assert!(out.join(f).exists(), "{f} written");
    }
}
