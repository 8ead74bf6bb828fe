//! The speed-trace driver on the shipped drive cycle, and `sim` refusing a duration the
//! machine cannot hold.

use dct_bench::lockstep::run_driveline;
use dct_scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs")
}

/// The first 40 s of the WLTC class 3b trace: a stop, a launch to 44.5 km/h, braking. The PI
/// driver must follow it with pedal and brake, recorded at 10 Hz.
#[test]
fn the_driver_follows_the_first_launch_of_the_cycle() {
    let mut s = Scenario::load(&configs().join("scenarios/drive_cycle_wltc3.toml")).expect("loads");
    assert_eq!(s.duration_s, 1800.0, "the cycle's full length");
    let trace = s.driver.speed_trace.clone().expect("a speed trace");
    assert_eq!(trace.points.len(), 1801);
    let sum: f64 = trace.points.iter().map(|p| p[1]).sum();
    assert!(
        (sum - 83758.6).abs() < 1e-6,
        "the regulation's checksum: {sum}"
    );
    s.duration_s = 40.0;
    let run = run_driveline(&s, true, &mut |_| {}).expect("runs");
    let d = run.summary.driver.expect("driver tracking");
    assert!(d.rms_error_km_h < 2.0, "{d:?}");
    assert!(d.max_error_km_h < 5.0, "{d:?}");
    assert!(
        d.braking_s > 10.0 && d.mean_pedal > 0.0,
        "pedal and brake both used: {d:?}"
    );
    let rows = &run.driver_trace.rows;
    assert_eq!(rows.len(), 400, "10 rows per simulated second");
    let at = |t: f64| rows.iter().find(|r| r[0] >= t).expect("row");
    // Standing until 11 s (brake held), about 44 km/h at 35 s.
    assert!(at(5.0)[2] < 0.5 && at(5.0)[4] > 0.0, "{:?}", at(5.0));
    assert!((at(35.0)[2] - at(35.0)[1]).abs() < 3.0, "{:?}", at(35.0));
    assert!(
        rows.iter().all(|r| r[3] == 0.0 || r[4] == 0.0),
        "never pedal and brake at once"
    );
    assert!(
        run.summary
            .shifts
            .iter()
            .any(|sh| sh.from == 1 && sh.to == 2),
        "shifts up"
    );
}

#[test]
fn sim_refuses_a_duration_the_machine_cannot_hold() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(configs().join("scenarios/runup_a.toml"))
        .unwrap()
        .replace("duration_s = 10.0", "duration_s = 1e9")
        .replace("\"../", &format!("\"{}/", configs().display()));
    let scenario = d.path().join("long.toml");
    std::fs::write(&scenario, text).unwrap();
    let out = d.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .args([
            "sim",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("duration_s = 1000000000 s")
            && err.contains("PB")
            && err.contains("available"),
        "{err}"
    );
    assert!(!err.contains("memory allocation"), "{err}");
    assert!(!out.join("series.csv").exists());
}
