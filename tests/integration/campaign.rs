//! `dct-bench sweep` and `merge` as a user runs them: real processes on small campaigns
//! (run-up cases of a fraction of a second), checked on the files they write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_dct-bench")
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench-configs/scenarios")
        .join(name)
}

/// A campaign file in `dir`: run-up (a) cut to `duration_s`, a grid of crossing time x oil
/// temperature (`n` x 2 cases).
fn small_campaign(dir: &Path, duration_s: f64, n: usize) -> PathBuf {
    let text = format!(
        "name = \"small\"\nscenarios = [{:?}]\n[set]\nduration_s = {duration_s}\n\
         [[axes]]\npath = \"tcu.crossing_time_s\"\nrange = {{ from = 0.2, to = 0.4, steps = {n} }}\n\
         [[axes]]\npath = \"plant.oil.temperature_c\"\nvalues = [40.0, 90.0]\n",
        scenario("runup_a.toml")
    );
    let path = dir.join("small.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn sweep(args: &[&str]) -> Output {
    Command::new(bin())
        .arg("sweep")
        .args(args)
        .output()
        .expect("dct-bench runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// results.csv without its last column (wall_s, the only timing).
fn csv_without_timing(dir: &Path) -> String {
    let t = std::fs::read_to_string(dir.join("results.csv")).expect("results.csv");
    t.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string())
        .collect::<Vec<_>>()
        .join("\n")
}

/// report.md up to its timing section.
fn report_without_timing(dir: &Path) -> String {
    let t = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    t.split("## Timing").next().unwrap_or_default().to_string()
}

fn pngs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".png"))
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_bad_value_names_file_case_and_axis_and_nothing_runs() {
    let d = tempfile::tempdir().unwrap();
    let c = d.path().join("bad.toml");
    std::fs::write(
        &c,
        format!(
            "name = \"bad\"\nscenarios = [{:?}]\n[[axes]]\npath = \"tcu.crossing_time_s\"\nvalues = [0.3, -1.0]\n",
            scenario("runup_a.toml")
        ),
    )
    .unwrap();
    let out = d.path().join("out");
    let o = sweep(&[c.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(t.contains("bad.toml: case 0001"), "{t}");
    assert!(
        t.contains("axis `tcu.crossing_time_s`")
            && t.contains("tcu_reference.toml: key `crossing_time_s`"),
        "{t}"
    );
    assert!(t.contains("nothing ran") && !out.exists(), "{t}");
    // A misspelt key is refused by the loader's unknown-key check, with the file.
    std::fs::write(
        &c,
        format!(
            "name = \"bad\"\nscenarios = [{:?}]\n[[axes]]\npath = \"plant.mesh.oil_viscosty_pa_s\"\nvalues = [0.02]\n",
            scenario("runup_a.toml")
        ),
    )
    .unwrap();
    let t = text(&sweep(&[c.to_str().unwrap(), "--check"]));
    assert!(
        t.contains("dct_paper.toml: key `mesh.oil_viscosty_pa_s`: unknown field"),
        "{t}"
    );
}

#[test]
fn an_override_that_varies_nothing_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let c = d.path().join("c.toml");
    // The rig has no TCU: a [tcu] table loads (its keys are valid) and varies nothing.
    std::fs::write(
        &c,
        format!(
            "name = \"c\"\nscenarios = [{:?}]\n[[axes]]\npath = \"tcu.kind\"\nvalues = [\"builtin\"]\n",
            scenario("rig_fig3.toml")
        ),
    )
    .unwrap();
    let o = sweep(&[c.to_str().unwrap(), "--check"]);
    let t = text(&o);
    assert!(
        o.status.code() == Some(2) && t.contains("would vary nothing"),
        "{t}"
    );
    std::fs::write(
        &c,
        format!(
            "name = \"c\"\nscenarios = [{:?}]\n[[axes]]\npath = \"rt.mlockall\"\nvalues = [true]\n",
            scenario("runup_a.toml")
        ),
    )
    .unwrap();
    let t = text(&sweep(&[c.to_str().unwrap(), "--check"]));
    assert!(t.contains("no effect in lockstep"), "{t}");
}

#[test]
fn killed_mid_campaign_then_resumed_equals_an_uninterrupted_run() {
    let d = tempfile::tempdir().unwrap();
    let c = small_campaign(d.path(), 0.4, 6);
    let whole = d.path().join("whole");
    let o = sweep(&[
        c.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", text(&o));

    let cut = d.path().join("cut");
    let mut child = Command::new(bin())
        .args([
            "sweep",
            c.to_str().unwrap(),
            "--out",
            cut.to_str().unwrap(),
            "--quiet",
            "--jobs",
            "1",
        ])
        .spawn()
        .unwrap();
    let cases = cut.join("cases");
    let t0 = Instant::now();
    let count = || {
        std::fs::read_dir(&cases)
            .map(|r| {
                r.flatten()
                    .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                    .count()
            })
            .unwrap_or(0)
    };
    while count() < 2 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    // SIGKILL: no handler, no cleanup.
    child.kill().unwrap();
    child.wait().unwrap();
    let done = count();
    assert!(
        (2..12).contains(&done),
        "killed mid-campaign: {done} of 12 done"
    );
    assert!(!cut.join("results.csv").exists(), "killed before the end");

    let again = sweep(&[
        c.to_str().unwrap(),
        "--out",
        cut.to_str().unwrap(),
        "--quiet",
    ]);
    let t = text(&again);
    assert!(
        t.contains("already holds") && again.status.code() == Some(2),
        "no silent overwrite: {t}"
    );
    let resumed = sweep(&[
        c.to_str().unwrap(),
        "--out",
        cut.to_str().unwrap(),
        "--resume",
        "--quiet",
    ]);
    assert!(
        resumed.status.code().is_some_and(|c| c <= 1),
        "{}",
        text(&resumed)
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        run["cases_run"].as_u64().unwrap() as usize,
        12 - done,
        "only the missing cases ran"
    );
    assert_eq!(csv_without_timing(&cut), csv_without_timing(&whole));
    assert_eq!(report_without_timing(&cut), report_without_timing(&whole));
    assert_eq!(
        csv_without_timing(&whole).lines().count(),
        13,
        "a header and 12 cases"
    );
}

#[test]
fn three_shards_merged_equal_the_unsharded_run() {
    let d = tempfile::tempdir().unwrap();
    let c = small_campaign(d.path(), 0.3, 4);
    let whole = d.path().join("whole");
    let o = sweep(&[
        c.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", text(&o));
    // Three separate processes, one per shard; shard 1 from the Kubernetes variable.
    let mut shard_dirs = Vec::new();
    for k in 0..3 {
        let dir = d.path().join(format!("shard-{k}"));
        let mut cmd = Command::new(bin());
        cmd.args([
            "sweep",
            c.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
            "--quiet",
            "--jobs",
            "1",
        ]);
        if k == 1 {
            cmd.args(["--shard", "auto/3"])
                .env("JOB_COMPLETION_INDEX", "1");
        } else {
            cmd.args(["--shard", &format!("{k}/3")]);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.code().is_some_and(|c| c <= 1), "{}", text(&o));
        shard_dirs.push(dir);
    }
    let shard1 = std::fs::read_to_string(shard_dirs[1].join("results.csv")).unwrap();
    let ids: Vec<&str> = shard1.lines().skip(1).map(|l| &l[..4]).collect();
    assert_eq!(ids, ["0001", "0004", "0007"], "case i in shard i mod 3");

    let merged = d.path().join("merged");
    let merge = |dirs: &[&PathBuf], out: &Path| {
        Command::new(bin())
            .arg("merge")
            .arg(out)
            .args(dirs)
            .output()
            .unwrap()
    };
    let o = merge(&shard_dirs.iter().collect::<Vec<_>>(), &merged);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", text(&o));
    assert_eq!(csv_without_timing(&merged), csv_without_timing(&whole));
    assert_eq!(
        report_without_timing(&merged),
        report_without_timing(&whole)
    );
    assert_eq!(pngs(&merged), pngs(&whole), "the same plots, byte for byte");

    // A missing shard, a shard given twice, a shard of another campaign: refused.
    let o = merge(&[&shard_dirs[0], &shard_dirs[1]], &d.path().join("m2"));
    assert!(
        o.status.code() == Some(2) && text(&o).contains("are in no shard"),
        "{}",
        text(&o)
    );
    let o = merge(
        &[
            &shard_dirs[0],
            &shard_dirs[1],
            &shard_dirs[2],
            &shard_dirs[2],
        ],
        &d.path().join("m3"),
    );
    assert!(text(&o).contains("in more than one shard"), "{}", text(&o));
    let other_dir = d.path().join("x");
    std::fs::create_dir_all(&other_dir).unwrap();
    let other = small_campaign(&other_dir, 0.2, 4);
    let odir = d.path().join("other");
    sweep(&[
        other.to_str().unwrap(),
        "--out",
        odir.to_str().unwrap(),
        "--quiet",
        "--shard",
        "2/3",
    ]);
    let o = merge(
        &[&shard_dirs[0], &shard_dirs[1], &odir],
        &d.path().join("m4"),
    );
    assert!(text(&o).contains("ran another campaign"), "{}", text(&o));
}

#[test]
fn a_diverging_case_is_recorded_as_an_error_and_the_campaign_goes_on() {
    let d = tempfile::tempdir().unwrap();
    let c = d.path().join("div.toml");
    // A 100 us substep for meshes of ~10 kHz: the explicit contact integration blows up.
    std::fs::write(
        &c,
        format!(
            "name = \"div\"\nscenarios = [{:?}]\n[set]\nduration_s = 0.3\n[[axes]]\npath = \"plant.solver.substep_s\"\nvalues = [5e-6, 1e-4]\n",
            scenario("runup_a.toml")
        ),
    )
    .unwrap();
    let out = d.path().join("out");
    let o = sweep(&[
        c.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{}", text(&o));
    assert!(
        rows[0].contains(",pass,") || rows[0].contains(",fail,"),
        "{}",
        rows[0]
    );
    assert!(
        rows[1].contains(",error,") && rows[1].contains("diverged"),
        "{}",
        rows[1]
    );
    assert_eq!(o.status.code(), Some(1));
}

/// Every shipped campaign resolves: a plant or TCU key renamed under it fails here, not in a
/// user's sweep.
#[test]
fn every_shipped_campaign_resolves() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/campaigns");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("bench-configs/campaigns") {
        let path = entry.expect("dir entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let file = dct_bench::campaign::spec::CampaignFile::load(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let resolved = dct_bench::campaign::resolve::resolve(&path, file)
            .unwrap_or_else(|errors| panic!("{}:\n{}", path.display(), errors.join("\n")));
        assert!(!resolved.cases.is_empty(), "{}: no cases", path.display());
        checked += 1;
    }
    assert!(
        checked >= 4,
        "only {checked} campaign files found in {}",
        dir.display()
    );
}
