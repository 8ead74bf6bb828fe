//! Criteria give verdicts and a JUnit file; a failing criterion fails.

use dct_bench::lockstep::run_driveline;
use dct_bench::verdicts::{facts_from_summary, write_verdicts};
use dct_scenario::{CriterionKind, CriterionSpec, Outcome, Scenario};
use std::path::Path;

fn scenario() -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml"),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_run_up_passes_its_criteria_and_a_strict_one_fails_in_junit() {
    let mut sc = scenario();
    assert!(
        sc.criteria.len() >= 5,
        "the run-up carries its acceptance criteria"
    );
    let run = run_driveline(&sc, false, &mut |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let facts = facts_from_summary(&run.summary);
    assert_eq!(facts.max_gear, 4);
    let dir = tempfile::tempdir().expect("temp dir");
    let verdicts = write_verdicts(dir.path(), &sc, &facts).expect("verdicts written");
    for v in &verdicts {
        // Bus and deadline criteria do not apply in lockstep; everything else passes.
        let expected = if v.kind == CriterionKind::MaxDeadlineMisses
            || v.kind == CriterionKind::MaxE2eErrors
        {
            Outcome::Skipped
        } else {
            Outcome::Pass
        };
        assert_eq!(v.outcome, expected, "{v:?}");
    }
    let junit = std::fs::read_to_string(dir.path().join("junit.xml")).expect("junit.xml");
    assert!(
        junit.contains(&format!("tests=\"{}\"", verdicts.len())) && !junit.contains("<failure"),
        "{junit}"
    );
    // A shift-time limit no DCT meets: that verdict fails, and says where.
    sc.criteria.push(CriterionSpec {
        name: "shift within 10 ms".into(),
        ..CriterionSpec::with_limit(CriterionKind::MaxShiftTimeS, 0.01)
    });
    let verdicts = write_verdicts(dir.path(), &sc, &facts).expect("verdicts written");
    let failed: Vec<_> = verdicts.iter().filter(|v| v.fails_scenario()).collect();
    assert_eq!(failed.len(), 1);
    assert!(failed[0].detail.contains("shift"), "{:?}", failed[0]);
    let junit = std::fs::read_to_string(dir.path().join("junit.xml")).expect("junit.xml");
    assert!(
        junit.contains("<failure") && junit.contains("shift within 10 ms"),
        "{junit}"
    );
}
