//! Unit tests of the criteria and their outcomes, on hand-made facts.

use super::*;
use crate::facts::{BenchFault, PhaseFacts};

fn shift(from: u8, to: u8, t: f64, duration_s: f64, tie_up_nm: f64) -> ShiftFacts {
    ShiftFacts {
        from,
        to,
        t_start_s: t,
        t_end_s: t + duration_s,
        duration_s,
        completed: true,
        torque_interruption: 0.3,
        clutch_slip_energy_j: 8000.0,
        tie_up_nm,
        quality: ShiftQuality {
            watched_to_s: t + duration_s + 1.0,
            ..ShiftQuality::default()
        },
    }
}

fn phase(name: &str, kind: &str, gear: u8, t0_s: f64, t1_s: f64, w: f64) -> PhaseFacts {
    PhaseFacts {
        name: name.into(),
        kind: kind.into(),
        gear,
        t0_s,
        t1_s,
        rattle_index_w: w,
    }
}

fn facts() -> RunFacts {
    RunFacts {
        shifts: vec![shift(1, 2, 1.5, 0.4, 20.0), shift(2, 3, 3.5, 0.9, 5.0)],
        launches: vec![],
        phases: vec![
            phase("running 1", "running", 1, 0.0, 1.5, 0.5),
            phase("preselect 2", "preselect", 1, 1.5, 1.9, 2.0),
            phase("running 2", "running", 2, 1.9, 3.5, 0.4),
            phase("running 3", "running", 3, 4.4, 5.0, 0.3),
        ],
        max_gear: 3,
        deadline_misses: 4,
        e2e_errors: 0,
        tcu_detected_faults: 2,
        entered_safe_state: false,
        safe_state_at_s: None,
        bus: true,
        timing_relaxed: None,
        bench_faults: vec![],
        faults_not_injected: false,
    }
}

fn spec(kind: CriterionKind, limit: f64) -> CriterionSpec {
    CriterionSpec::with_limit(kind, limit)
}

fn sequence(shifts: &[&str]) -> CriterionSpec {
    CriterionSpec {
        limit: None,
        sequence: Some(shifts.iter().map(|s| s.to_string()).collect()),
        ..spec(CriterionKind::ShiftSequence, 0.0)
    }
}

fn outcome(c: &CriterionSpec, f: &RunFacts) -> Outcome {
    c.judge(f).outcome
}

/// A bench fault from `t` on: the bench fell silent 8 ms.
fn stalled_at(t: f64) -> RunFacts {
    RunFacts {
        bench_faults: vec![BenchFault {
            start_s: t,
            length_s: 0.002,
            max_lag_ms: 8.0,
            timeouts_crossed: vec!["BENCH_ClutchFb 6 ms".into()],
            ..BenchFault::default()
        }],
        ..facts()
    }
}

#[test]
fn upper_limits_judge_the_worst_shift() {
    let v = spec(CriterionKind::MaxShiftTimeS, 0.8).judge(&facts());
    assert!(
        v.outcome == Outcome::Fail && v.measured == Some(0.9) && v.detail.contains("shift 2-3"),
        "{v:?}"
    );
    let pass = |k, l| outcome(&spec(k, l), &facts()) == Outcome::Pass;
    assert!(pass(CriterionKind::MaxShiftTimeS, 1.0));
    assert!(!pass(CriterionKind::MaxTieUpNm, 10.0));
    assert!(pass(CriterionKind::MaxClutchSlipEnergyJ, 9000.0));
    assert!(!pass(CriterionKind::MaxTorqueInterruption, 0.25));
}

#[test]
fn rattle_index_can_be_limited_to_a_phase_kind() {
    let mut c = spec(CriterionKind::MaxRattleIndexW, 1.0);
    assert_eq!(outcome(&c, &facts()), Outcome::Fail);
    c.phase = Some("running".into());
    assert_eq!(outcome(&c, &facts()), Outcome::Pass);
    c.phase = Some("crossing".into());
    assert_eq!(outcome(&c, &facts()), Outcome::NotJudged);
}

#[test]
fn counts_gears_and_safe_state() {
    let o = |k, l| outcome(&spec(k, l), &facts());
    assert_eq!(o(CriterionKind::MaxDeadlineMisses, 3.0), Outcome::Fail);
    assert_eq!(o(CriterionKind::MaxE2eErrors, 0.0), Outcome::Pass);
    assert_eq!(o(CriterionKind::MinTcuDetectedFaults, 1.0), Outcome::Pass);
    assert_eq!(o(CriterionKind::MinGearReached, 4.0), Outcome::Fail);
    assert_eq!(o(CriterionKind::MinGearReached, 3.0), Outcome::Pass);
    assert_eq!(o(CriterionKind::SafeState, 1.0), Outcome::Fail);
    assert_eq!(o(CriterionKind::SafeState, 0.0), Outcome::Pass);
    assert_eq!(
        spec(CriterionKind::MaxDeadlineMisses, 3.0)
            .judge(&facts())
            .judges,
        Judges::Bench
    );
    assert_eq!(
        spec(CriterionKind::MinGearReached, 3.0)
            .judge(&facts())
            .judges,
        Judges::Tcu
    );
}

#[test]
fn bus_criteria_are_skipped_in_lockstep_and_deadlines_when_relaxed() {
    let mut f = facts();
    f.bus = false;
    f.e2e_errors = 5;
    let v = spec(CriterionKind::MaxE2eErrors, 0.0).judge(&f);
    assert!(
        v.outcome == Outcome::Skipped
            && v.reason.as_deref().is_some_and(|s| s.contains("lockstep")),
        "{v:?}"
    );
    assert_eq!(
        outcome(&spec(CriterionKind::MaxShiftTimeS, 0.8), &f),
        Outcome::Fail
    );
    let mut f = facts();
    f.timing_relaxed = Some("in the VM".into());
    let v = spec(CriterionKind::MaxDeadlineMisses, 3.0).judge(&f);
    assert!(
        v.outcome == Outcome::Skipped
            && v.reason.as_deref().is_some_and(|s| s.contains("in the VM")),
        "{v:?}"
    );
    // Relaxing timing leaves the other bus criteria binding.
    f.e2e_errors = 1;
    assert_eq!(
        outcome(&spec(CriterionKind::MaxE2eErrors, 0.0), &f),
        Outcome::Fail
    );
}

#[test]
fn nothing_to_judge_is_not_judged_and_fails_unless_optional() {
    let mut c = spec(CriterionKind::MaxShiftTimeS, 0.1);
    let v = c.judge(&RunFacts::default());
    assert!(
        v.outcome == Outcome::NotJudged
            && v.measured.is_none()
            && v.fails_scenario()
            && v.reason.as_deref().is_some_and(|r| r.contains("optional")),
        "{v:?}"
    );
    c.optional = true;
    let v = c.judge(&RunFacts::default());
    assert!(
        v.outcome == Outcome::NotJudged && !v.fails_scenario(),
        "{v:?}"
    );
    assert_eq!(
        crate::ScenarioOutcome::of(&[v]),
        crate::ScenarioOutcome::Pass
    );
}

#[test]
fn the_shift_sequence_must_be_exact() {
    assert_eq!(outcome(&sequence(&["1-2", "2-3"]), &facts()), Outcome::Pass);
    assert_eq!(outcome(&sequence(&["1-2"]), &facts()), Outcome::Fail);
    assert_eq!(
        outcome(&sequence(&["1-2", "2-3", "3-4"]), &facts()),
        Outcome::Fail
    );
    assert_eq!(outcome(&sequence(&["2-1", "1-2"]), &facts()), Outcome::Fail);
    let v = sequence(&["1-2", "2-1", "1-2"]).judge(&RunFacts::default());
    assert!(
        v.outcome == Outcome::Fail && v.detail.contains("shifts none"),
        "{v:?}"
    );
    assert_eq!(outcome(&sequence(&[]), &RunFacts::default()), Outcome::Pass);
}

#[test]
fn an_unfinished_shift_counts_in_the_sequence_but_not_in_shift_limits() {
    let mut f = facts();
    f.shifts[1].completed = false;
    f.shifts[1].duration_s = 5.0;
    assert_eq!(outcome(&sequence(&["1-2", "2-3"]), &f), Outcome::Pass);
    assert_eq!(
        outcome(&spec(CriterionKind::MaxShiftTimeS, 0.8), &f),
        Outcome::Pass
    );
    f.shifts[0].completed = false;
    assert_eq!(
        outcome(&spec(CriterionKind::MaxShiftTimeS, 0.8), &f),
        Outcome::NotJudged
    );
}

#[test]
fn a_lockstep_run_of_a_fault_scenario_judges_nothing() {
    let f = RunFacts {
        faults_not_injected: true,
        ..facts()
    };
    let v = judge_all(
        &[sequence(&[]), spec(CriterionKind::MaxShiftTimeS, 0.8)],
        &f,
    );
    assert!(
        v.iter().all(|v| v.outcome == Outcome::Skipped
            && v.reason.as_deref().is_some_and(|r| r.contains("[faults]"))),
        "{v:?}"
    );
    assert_eq!(crate::ScenarioOutcome::of(&v), crate::ScenarioOutcome::Pass);
}

#[test]
fn a_bench_fault_invalidates_what_the_tcu_did_after_it() {
    // Bench fault at 2.0 s: after the 1-2 shift (1.5-1.9 s), before the 2-3 (3.5-4.4 s).
    let f = stalled_at(2.0);
    // The slow 2-3 shift came after the fault: not held against the TCU.
    let v = spec(CriterionKind::MaxShiftTimeS, 0.8).judge(&f);
    assert!(
        v.outcome == Outcome::Invalid
            && v.reason.as_deref().is_some_and(
                |r| r.contains("8.0 ms at 2.000 s") && r.contains("BENCH_ClutchFb 6 ms")
            ),
        "{v:?}"
    );
    // A shift over its limit before the fault stays a failure.
    assert_eq!(
        outcome(&spec(CriterionKind::MaxTieUpNm, 10.0), &f),
        Outcome::Fail
    );
    // A pass on a partial run is no pass.
    assert_eq!(
        outcome(&spec(CriterionKind::MaxTieUpNm, 30.0), &f),
        Outcome::Invalid
    );
    // A gear reached before the fault is reached; one not reached is not judgeable.
    assert_eq!(
        outcome(&spec(CriterionKind::MinGearReached, 2.0), &f),
        Outcome::Pass
    );
    assert_eq!(
        outcome(&spec(CriterionKind::MinGearReached, 3.0), &f),
        Outcome::Invalid
    );
    // Whole-run counts cannot be split at the fault.
    assert_eq!(
        outcome(&spec(CriterionKind::MaxE2eErrors, 0.0), &f),
        Outcome::Invalid
    );
    // The sequence: right so far is not judgeable, wrong so far is a failure, complete
    // before the fault is a pass.
    assert_eq!(outcome(&sequence(&["1-2", "2-3"]), &f), Outcome::Invalid);
    assert_eq!(outcome(&sequence(&["1-3"]), &f), Outcome::Fail);
    assert_eq!(outcome(&sequence(&["1-2"]), &f), Outcome::Pass);
    // The bench's own criterion is judged as ever.
    assert_eq!(
        outcome(&spec(CriterionKind::MaxDeadlineMisses, 3.0), &f),
        Outcome::Fail
    );
    // The safe state after the fault is the bench's doing.
    let mut safe = stalled_at(2.0);
    safe.entered_safe_state = true;
    safe.safe_state_at_s = Some(2.01);
    assert_eq!(
        outcome(&spec(CriterionKind::SafeState, 0.0), &safe),
        Outcome::Invalid
    );
    assert_eq!(
        outcome(&spec(CriterionKind::SafeState, 1.0), &safe),
        Outcome::Invalid
    );
    safe.safe_state_at_s = Some(1.0);
    assert_eq!(
        outcome(&spec(CriterionKind::SafeState, 0.0), &safe),
        Outcome::Fail
    );
    assert_eq!(
        outcome(&spec(CriterionKind::SafeState, 1.0), &safe),
        Outcome::Pass
    );
}

#[test]
fn the_scenario_says_whose_fault_it_is() {
    use crate::ScenarioOutcome as S;
    let judge = |f: &RunFacts, c: &[CriterionSpec]| S::of(&judge_all(c, f));
    let slow = spec(CriterionKind::MaxShiftTimeS, 0.8);
    let misses = spec(CriterionKind::MaxDeadlineMisses, 3.0);
    let gear = spec(CriterionKind::MinGearReached, 3.0);
    assert_eq!(judge(&facts(), std::slice::from_ref(&gear)), S::Pass);
    assert_eq!(judge(&facts(), &[slow.clone(), misses.clone()]), S::Fail);
    assert_eq!(
        judge(&facts(), &[gear.clone(), misses.clone()]),
        S::BenchFault
    );
    assert_eq!(
        judge(&stalled_at(2.0), std::slice::from_ref(&gear)),
        S::BenchFault
    );
    assert_eq!(judge(&stalled_at(2.0), &[slow, gear]), S::BenchFault);
    // A TCU failure before the fault is the TCU's.
    let tie_up = spec(CriterionKind::MaxTieUpNm, 10.0);
    assert_eq!(judge(&stalled_at(2.0), &[tie_up, misses]), S::Fail);
}

#[test]
fn bad_specs_are_refused() {
    let at = |c: &CriterionSpec| c.validate("criteria[2]").unwrap_err().0;
    assert_eq!(
        at(&spec(CriterionKind::MaxShiftTimeS, -1.0)),
        "criteria[2].limit"
    );
    assert_eq!(
        at(&spec(CriterionKind::SafeState, 0.5)),
        "criteria[2].limit"
    );
    let mut c = spec(CriterionKind::MaxShiftTimeS, 1.0);
    c.phase = Some("running".into());
    assert_eq!(at(&c), "criteria[2].phase");
    c = spec(CriterionKind::MaxShiftTimeS, 1.0);
    c.limit = None;
    assert_eq!(at(&c), "criteria[2].limit");
    assert_eq!(at(&sequence(&["1-2", "2-2"])), "criteria[2].sequence[1]");
    assert_eq!(at(&sequence(&["1-7"])), "criteria[2].sequence[0]");
    let mut s = sequence(&["1-2"]);
    s.limit = Some(1.0);
    assert_eq!(at(&s), "criteria[2].limit");
    s = sequence(&["1-2"]);
    s.sequence = None;
    assert_eq!(at(&s), "criteria[2].sequence");
    assert!(sequence(&["1-2", "2-1"]).validate("c").is_ok());
}

#[test]
fn nothing_after_a_latched_safe_state_counts_towards_a_pass() {
    // Safe state at 2.0 s: the 2-3 shift (3.5 s) and the phases after it are no evidence.
    let mut f = facts();
    f.entered_safe_state = true;
    f.safe_state_at_s = Some(2.0);
    let v = spec(CriterionKind::MaxShiftTimeS, 0.8).judge(&f);
    assert_eq!(v.outcome, Outcome::Pass, "{v:?}");
    assert!(v.detail.contains("shift 1-2") && v.detail.contains("safe state at 2.000 s"));
    // Gear 3 was reached after it: not reached as far as the criterion is concerned.
    assert_eq!(
        outcome(&spec(CriterionKind::MinGearReached, 3.0), &f),
        Outcome::Fail
    );
    assert_eq!(
        outcome(&spec(CriterionKind::MinGearReached, 2.0), &f),
        Outcome::Pass
    );
    // The sequence must be complete before the safe state (no prefix rule, unlike a bench
    // fault: the safe state here is no bench artefact).
    assert_eq!(outcome(&sequence(&["1-2", "2-3"]), &f), Outcome::Fail);
    assert_eq!(outcome(&sequence(&["1-2"]), &f), Outcome::Pass);
    // Phases only after it: nothing to judge, which fails unless optional.
    let mut late = spec(CriterionKind::MaxRattleIndexW, 1.0);
    late.phase = Some("running".into());
    f.safe_state_at_s = Some(0.5);
    assert_eq!(outcome(&late, &f), Outcome::NotJudged);
    // The safe-state criterion itself is judged on the entry.
    assert_eq!(
        outcome(&spec(CriterionKind::SafeState, 1.0), &f),
        Outcome::Pass
    );
}

fn quality(jerk: f64, dip: Option<f64>, watched_to_s: f64) -> ShiftQuality {
    ShiftQuality {
        peak_jerk_m_s3: jerk,
        acceleration_dip_pct: dip,
        watched_to_s,
        ..ShiftQuality::default()
    }
}

fn criterion(kind: &str, limit: f64) -> CriterionSpec {
    toml::from_str(&format!("name = \"q\"\nkind = \"{kind}\"\nlimit = {limit}"))
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn shift_quality_criteria_judge_shifts_and_launches() {
    let mut s = shift(1, 2, 2.0, 0.5, 0.0);
    s.quality = quality(8.0, Some(30.0), 3.5);
    let f = RunFacts {
        shifts: vec![s],
        launches: vec![crate::facts::LaunchFacts {
            t_start_s: 0.0,
            t_end_s: 1.0,
            completed: true,
            clutch_slip_energy_j: 20_000.0,
            quality: quality(12.0, None, 2.0),
        }],
        ..RunFacts::default()
    };
    let v = criterion("max_peak_jerk_m_s3", 10.0).judge(&f);
    assert_eq!(v.outcome, Outcome::Fail, "{v:?}");
    assert_eq!(v.measured, Some(12.0), "the launch is the worst: {v:?}");
    assert!(v.detail.contains("launch at 0.00 s"), "{}", v.detail);
    let v = criterion("max_acceleration_dip_pct", 40.0).judge(&f);
    assert_eq!(
        (v.outcome, v.measured),
        (Outcome::Pass, Some(30.0)),
        "{v:?}"
    );
    let v = criterion("max_launch_slip_energy_j", 15_000.0).judge(&f);
    assert_eq!(v.outcome, Outcome::Fail, "{v:?}");
    // No decay found anywhere: nothing to judge, which fails unless optional.
    let v = criterion("max_shuffle_decay_s", 0.5).judge(&f);
    assert_eq!(v.outcome, Outcome::NotJudged, "{v:?}");
}

#[test]
fn shift_quality_watched_into_a_bench_fault_is_not_evidence() {
    let mut s = shift(1, 2, 2.0, 0.5, 0.0);
    s.quality = quality(3.0, Some(10.0), 4.0);
    let f = RunFacts {
        shifts: vec![s],
        bench_faults: vec![BenchFault {
            start_s: 3.0,
            ..BenchFault::default()
        }],
        ..RunFacts::default()
    };
    // The shift ended at 2.5 s, but its shuffle watch ran to 4 s, past the fault at 3 s.
    let v = criterion("max_peak_jerk_m_s3", 10.0).judge(&f);
    assert_eq!(v.outcome, Outcome::Invalid, "{v:?}");
}

#[test]
fn a_misspelt_quality_kind_is_an_error() {
    let e = toml::from_str::<CriterionSpec>("name = \"q\"\nkind = \"max_jerk\"\nlimit = 1")
        .expect_err("unknown kind");
    assert!(e.to_string().contains("max_peak_jerk_m_s3"), "{e}");
}
