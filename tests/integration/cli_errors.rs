//! User errors on the command line: with RUST_BACKTRACE=1 set (as many CI runners and shells
//! do) a missing file, an unknown key or a bad value prints its message with the chain of
//! causes and exits 2, without a stack backtrace; backtraces are for panics only.

use std::path::Path;
use std::process::{Command, Output};

fn bench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("dct-bench runs")
}

/// A copy of the run-up scenario (and the files it names) with `edit` applied to its text.
fn broken_scenario(dir: &Path, edit: impl Fn(&str) -> String) -> String {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs");
    let scenarios = dir.join("scenarios");
    std::fs::create_dir_all(&scenarios).unwrap();
    for f in ["dct_paper.toml", "tcu_reference.toml"] {
        std::fs::copy(configs.join(f), dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(configs.join("scenarios/runup_a.toml")).unwrap();
    let path = scenarios.join("broken.toml");
    std::fs::write(&path, edit(&text)).unwrap();
    path.display().to_string()
}

fn assert_user_error(out: &Output, message: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(message),
        "message {message:?} missing: {stderr}"
    );
    assert!(
        !stderr.to_lowercase().contains("stack backtrace"),
        "a user error printed a backtrace: {stderr}"
    );
    assert!(stderr.starts_with("error: "), "{stderr}");
}

#[test]
fn a_missing_scenario_file_is_one_message_and_exit_2() {
    let out = bench(&["sim", "no/such/scenario.toml", "--out", "/nonexistent/x"]);
    assert_user_error(&out, "no/such/scenario.toml");
}

#[test]
fn a_bad_value_and_an_unknown_key_name_the_key_without_a_backtrace() {
    let tmp = tempfile::tempdir().unwrap();
    let bad_value = broken_scenario(tmp.path(), |t| {
        t.replace("duration_s = 10.0", "duration_s = -5.0")
    });
    let out = bench(&[
        "sim",
        &bad_value,
        "--out",
        tmp.path().join("o").to_str().unwrap(),
    ]);
    assert_user_error(&out, "duration_s");

    let unknown_key = broken_scenario(tmp.path(), |t| format!("no_such_key = 1\n{t}"));
    let out = bench(&[
        "sim",
        &unknown_key,
        "--out",
        tmp.path().join("o").to_str().unwrap(),
    ]);
    assert_user_error(&out, "no_such_key");
}

#[test]
fn help_lists_the_exit_codes() {
    let out = bench(&["--help"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0));
    for code in [
        "0  done",
        "1  the TCU failed",
        "4  no TCU criterion failed",
        "2  a user or setup error",
        "3  run: a tick hung",
    ] {
        assert!(
            stdout.contains(code),
            "{code:?} missing from --help: {stdout}"
        );
    }
}
