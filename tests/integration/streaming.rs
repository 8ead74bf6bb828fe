//! Streamed lockstep runs (`dct-bench sim`, campaign `--keep-runs`): the series written to disk
//! tick by tick are the bytes an in-memory recording gives, the summary is the same, the
//! plots are written; and a run whose series the disk cannot hold is refused up front.

use dct_bench::lockstep::{run_driveline, run_driveline_into};
use dct_bench::streaming::StreamingRecorder;
use dct_scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::Command;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs")
}

fn without_wall(mut s: dct_bench::summary::RunSummary) -> String {
    s.wall_s = 0.0;
    serde_json::to_string(&s).expect("serialises")
}

/// 1.5 s of the drive cycle: a speed-trace driver (driver.csv) and the run-up's plant.
fn short_cycle() -> Scenario {
    let mut s = Scenario::load(&configs().join("scenarios/drive_cycle_wltc3.toml")).expect("loads");
    s.duration_s = 1.5;
    s
}

#[test]
fn streamed_series_are_the_bytes_of_the_recording_in_memory() {
    let scenario = short_cycle();
    let d = tempfile::tempdir().unwrap();
    for every in [1usize, 7] {
        let mem = run_driveline(&scenario, true, &mut |_| {}).expect("runs in memory");
        let want = d.path().join(format!("memory-{every}.csv"));
        dct_bench::rundir::write_series_csv(&want, &mem.recording, every).unwrap();
        let want_driver = d.path().join(format!("memory-driver-{every}.csv"));
        mem.driver_trace.write_csv(&want_driver).unwrap();

        let dir = d.path().join(format!("streamed-{every}"));
        std::fs::create_dir_all(&dir).unwrap();
        let mut rec = StreamingRecorder::create(&dir, &scenario, Some(every)).unwrap();
        let summary = run_driveline_into(&scenario, &mut rec, &mut |_| {}).expect("streams");
        rec.finish(&scenario, &summary).expect("series and plots");

        let got = std::fs::read(dir.join("series.csv")).unwrap();
        let rows = got.iter().filter(|&&b| b == b'\n').count();
        assert_eq!(rows as u64, 1 + scenario.ticks().div_ceil(every as u64));
        assert!(
            got == std::fs::read(&want).unwrap(),
            "series.csv, every {every}"
        );
        assert_eq!(
            std::fs::read(dir.join("driver.csv")).unwrap(),
            std::fs::read(&want_driver).unwrap(),
            "driver.csv"
        );
        assert_eq!(without_wall(summary), without_wall(mem.summary), "summary");
        for png in [
            "speeds.png",
            "relative_motion.png",
            "scalogram_g2.png",
            "scalogram_g3.png",
            "scalogram_g4.png",
        ] {
            let len = std::fs::metadata(dir.join(png)).map_or(0, |m| m.len());
            assert!(len > 1000, "{png}: {len} B");
        }
    }
}

#[test]
fn a_series_the_disk_cannot_hold_is_refused_before_the_run() {
    let d = tempfile::tempdir().unwrap();
    // 30 days of drive cycle at every tick: tens of TB of series.csv.
    let text = std::fs::read_to_string(configs().join("scenarios/drive_cycle_wltc3.toml"))
        .unwrap()
        .replace("duration_s = 1800.0", "duration_s = 2592000.0")
        .replace("\"../", &format!("\"{}/", configs().display()));
    let scenario = d.path().join("month.toml");
    std::fs::write(&scenario, text).unwrap();
    let out = d.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .args(["sim", scenario.to_str().unwrap(), "--out"])
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "a setup error: {err}");
    assert!(
        err.contains("duration_s = 2592000 s")
            && err.contains("TB of series.csv")
            && err.contains("--series-every"),
        "{err}"
    );
    assert!(
        !out.join("series.csv").exists(),
        "refused before writing anything"
    );
}
