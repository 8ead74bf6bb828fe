//! `dct-bench paper` on the reduced sweeps (2 values per sensitivity axis instead of 4-5; every
//! run-up, the vehicle run and the rig in full): every claim paper.md makes is checked here.
//! Reduced: only the sweeps; the figure rows and the timeline are the full command's.
//!
//! One test runs the report once (about 15 s of CPU) and makes every check on it: nextest
//! runs each test in a process of its own, which would compute the report once per test.

use dct_bench::campaign::store::CaseStatus;
use dct_bench::paper::figures::Row;
use dct_bench::paper::timeline::{End, PAPER_EVENTS, TOLERANCE_S};
use dct_bench::paper::{reproduce, PaperOptions, PaperReport, SweepSize};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs")
}

struct Done {
    dir: tempfile::TempDir,
    report: PaperReport,
}

fn report() -> &'static Done {
    static DONE: OnceLock<Done> = OnceLock::new();
    DONE.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let opts = PaperOptions {
            out: dir.path().to_path_buf(),
            configs: configs(),
            size: SweepSize::Reduced,
            jobs: 2,
        };
        let report = reproduce(&opts).unwrap_or_else(|e| panic!("{e:#}"));
        Done { dir, report }
    })
}

#[test]
fn the_reduced_paper_report_backs_every_claim() {
    report();
    let checks: [(&str, fn()); 5] = [
        (
            "rows hold",
            every_row_gives_the_outcome_its_explanation_was_written_for,
        ),
        (
            "rows in paper.md",
            every_asked_figure_and_the_40_percent_claim_have_a_row_in_paper_md,
        ),
        ("plots", plots_of_every_run_are_pngs),
        (
            "timeline",
            the_paper_timeline_calibration_puts_every_instant_within_the_tolerance,
        ),
        (
            "sweeps",
            the_sensitivity_sweeps_ran_the_shipped_axes_and_agree_with_the_direct_run,
        ),
    ];
    // Every check runs, so that one failure does not hide the others.
    let failed: Vec<&str> = checks
        .iter()
        .filter(|(_, check)| std::panic::catch_unwind(check).is_err())
        .map(|(name, _)| *name)
        .collect();
    assert!(
        failed.is_empty(),
        "failed checks (messages above): {failed:?}"
    );
}

fn show(rows: &[&Row]) -> String {
    rows.iter()
        .map(|r| {
            format!(
                "{} {}: paper {} / ours {} / {}",
                r.figure, r.what, r.paper, r.ours, r.difference
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn every_row_gives_the_outcome_its_explanation_was_written_for() {
    let r = &report().report;
    eprintln!("{}", dct_bench::paper::markdown::console_table(&r.rows));
    let stale = r.unexplained();
    assert!(stale.is_empty(), "rows to review:\n{}", show(&stale));
}

/// The figures a row covers: "Fig. 4" -> [4], "Figs. 9-12" -> 9..=12, "Figs. 9, 12" -> [9, 12].
fn figures_of(label: &str) -> Vec<u32> {
    let Some(rest) = label
        .strip_prefix("Figs. ")
        .or_else(|| label.strip_prefix("Fig. "))
    else {
        return vec![];
    };
    let mut out = Vec::new();
    for part in rest.split(',').map(str::trim) {
        let part = part.split_whitespace().next().unwrap_or("");
        match part.split_once('-') {
            Some((a, b)) => {
                if let (Ok(a), Ok(b)) = (a.parse::<u32>(), b.parse::<u32>()) {
                    out.extend(a..=b);
                }
            }
            None => out.extend(part.parse::<u32>().ok()),
        }
    }
    out
}

fn every_asked_figure_and_the_40_percent_claim_have_a_row_in_paper_md() {
    let d = report();
    let md = std::fs::read_to_string(d.dir.path().join("paper.md")).expect("paper.md written");
    assert_eq!(
        md, d.report.markdown,
        "paper.md is what the report returned"
    );
    let covered: Vec<u32> = d
        .report
        .rows
        .iter()
        .flat_map(|r| figures_of(&r.figure))
        .collect();
    for fig in [4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15] {
        assert!(covered.contains(&fig), "no row for Fig. {fig}: {covered:?}");
    }
    let claim = d
        .report
        .rows
        .iter()
        .find(|r| r.figure.contains("7.2"))
        .expect("a row for section 7.2's ~40 %");
    assert!(claim.paper.contains("40 %"), "{claim:?}");
    for r in &d.report.rows {
        assert!(
            md.contains(&r.ours.replace('|', "/")),
            "paper.md lacks {r:?}"
        );
        assert!(!r.paper.is_empty() && !r.difference.is_empty(), "{r:?}");
    }
    for heading in [
        "## Figure by figure",
        "## Timeline (Figs. 9-12)",
        "## Sensitivities",
    ] {
        assert!(md.contains(heading), "paper.md lacks {heading}");
    }
}

fn plots_of_every_run_are_pngs() {
    let d = report();
    let runs = d.dir.path().join("runs");
    for run in [
        "runup_a",
        "runup_b",
        "runup_a_paper_timeline",
        "runup_b_paper_timeline",
    ] {
        for png in [
            "speeds.png",
            "relative_motion.png",
            "rattle_map.png",
            "scalogram_g2.png",
            "scalogram_g3.png",
            "scalogram_g4.png",
        ] {
            let p = runs.join(run).join(png);
            let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(
                bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000,
                "{}",
                p.display()
            );
        }
    }
    for s in [
        "paper_crossing_duration",
        "paper_preselect_timing",
        "paper_lubrication_sweep",
    ] {
        let p = d.dir.path().join("sweeps").join(s);
        assert!(
            p.join("report.md").is_file() && p.join("results.csv").is_file(),
            "{}",
            p.display()
        );
    }
}

fn phase_instant(summary: &serde_json::Value, name: &str, end: End) -> Option<f64> {
    summary["phases"]
        .as_array()?
        .iter()
        .find(|p| p["name"] == name)
        .and_then(|p| {
            p[match end {
                End::Start => "t0_s",
                End::End => "t1_s",
            }]
            .as_f64()
        })
}

fn the_paper_timeline_calibration_puts_every_instant_within_the_tolerance() {
    let d = report();
    // Read back from the runs' summary.json, not from the report's own table.
    for e in PAPER_EVENTS {
        let run = format!("runup_{}_paper_timeline", e.strategy);
        let path = d.dir.path().join("runs").join(&run).join("summary.json");
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).expect("summary.json")).expect("json");
        let t = phase_instant(&s, e.phase, e.end)
            .unwrap_or_else(|| panic!("{run}: no phase `{}`", e.phase));
        eprintln!(
            "({}) {} {:?}: paper {:.2} s, ours {t:.3} s",
            e.strategy, e.phase, e.end, e.paper_s
        );
        assert!(
            (t - e.paper_s).abs() <= TOLERANCE_S,
            "({}) {} {:?}: paper {} s, ours {t:.3} s",
            e.strategy,
            e.phase,
            e.end,
            e.paper_s
        );
    }
    let t = &d.report.timeline;
    assert!(
        t.scenario_differences.is_empty(),
        "the timeline scenarios differ from the run-ups in more than their calibration: {:?}",
        t.scenario_differences
    );
    assert!(!t.tuned.is_empty(), "no tuned key declared");
    let md = &d.report.markdown;
    assert!(
        md.contains("tuned: these TCU keys, to match the timeline"),
        "declaration missing"
    );
    for k in &t.tuned {
        assert!(
            md.contains(&format!("`{}`", k.key)),
            "tuned key {} not declared",
            k.key
        );
        assert!(
            k.key != "strategy",
            "the strategy is the scenario's, not a timeline key"
        );
    }
}

fn the_sensitivity_sweeps_ran_the_shipped_axes_and_agree_with_the_direct_run() {
    let d = report();
    let sweeps = &d.report.sweeps;
    assert_eq!(sweeps.len(), 3);
    let counts: Vec<usize> = sweeps.iter().map(|s| s.cases.len()).collect();
    assert_eq!(counts, [2, 2, 4], "the reduced sweeps' sizes");
    for s in sweeps {
        for c in &s.cases {
            assert!(
                c.status != CaseStatus::Error,
                "{}: {:?} gave no result: {}",
                s.name,
                c.values,
                c.reason
            );
            assert_eq!(
                c.shifts, 3,
                "{}: {:?}: the run-up's three upshifts",
                s.name, c.values
            );
            assert!(
                c.metrics.iter().all(|m| m.is_some_and(f64::is_finite)),
                "{}: {c:?}",
                s.name
            );
        }
    }
    // The lubrication sweep's full meatus at 50.7 degC is run-up (a) itself: the campaign
    // path must give the direct run's figure to the last bit (same scenario, same code).
    let lub = &sweeps[2];
    let nominal = lub.case(&[2e-3, 50.7]).expect("full meatus at 50.7 degC");
    let s = std::fs::read(d.dir.path().join("runs/runup_a/summary.json")).expect("summary");
    let v: serde_json::Value = serde_json::from_slice(&s).expect("json");
    let direct: f64 = v["phases"]
        .as_array()
        .expect("phases")
        .iter()
        .map(|p| {
            let f = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
            f("rattle_index_w") * (f("t1_s") - f("t0_s"))
        })
        .sum();
    assert_eq!(
        nominal.metrics[0],
        Some(direct),
        "rattle energy: sweep vs direct run-up (a)"
    );
    // Three temperatures are three viscosities; 50.7 degC is Table A3's 0.02 Pa s.
    let mu = |t: f64| {
        lub.case(&[2e-3, t])
            .and_then(|c| c.viscosity_pa_s)
            .expect("viscosity")
    };
    assert!((mu(50.7) - 0.02).abs() < 5e-4, "{}", mu(50.7));
    assert!(mu(20.0) > 3.0 * mu(50.7), "{} vs {}", mu(20.0), mu(50.7));
    for s in sweeps {
        assert!(
            d.report.markdown.contains(&format!("### {}", s.title)),
            "paper.md lacks the table of {}",
            s.name
        );
    }
}

#[test]
fn a_missing_configs_directory_is_a_clean_error() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dct-bench"))
        .args(["paper", "--reduced", "--configs"])
        .arg(dir.path().join("nowhere"))
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .expect("dct-bench runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("nowhere") && !err.contains("panicked"),
        "{err}"
    );
}
