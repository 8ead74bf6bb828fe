//! `dct-bench run --clock virtual` and `dct-tcu --clock virtual` as two processes over a
//! host-only Unix datagram pair (`--iface unix:NAME`): the run steps exactly as the same run
//! with the built-in TCU in process (the same journal, so every tick's digest; the same
//! candump log apart from the wall-timed Ready frames). tests/integration/vcan_e2e.rs checks the same
//! over vcan0 in the VM.

use crate::common;

use common::sil;
use std::process::Command;

#[test]
fn two_processes_over_a_unix_pair_step_exactly_as_the_in_process_run() {
    let d = tempfile::tempdir().expect("temp dir");
    // Launch and the 1-2 shift (~2.3 s).
    let sc = sil::runup(d.path(), "a", 3.0, 2);
    let iface = format!("unix:pair-test-{}", std::process::id());
    let p = sil::pair(d.path(), "pair", &sc, &iface, "a");
    p.assert_passed_to_the_final_step();
    assert!(p.tcu["tcu"]["final_gear"].as_u64() >= Some(2), "{}", p.tcu);
    p.assert_same_as_in_process(&sc, d.path());
}

#[test]
fn a_unix_pair_in_real_time_is_refused_with_the_fix() {
    let d = tempfile::tempdir().expect("temp dir");
    let o = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .args([
            "run",
            "--iface",
            "unix:nobody",
            "--duration-s",
            "0.01",
            "--no-rt",
        ])
        .arg("--out")
        .arg(d.path().join("out"))
        .output()
        .expect("dct-bench starts");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("--clock virtual"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}
