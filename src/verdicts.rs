//! Verdicts: a run's facts judged against the scenario's criteria, written as `verdicts.json`
//! and `junit.xml` for CI systems.

use crate::realtime::RealtimeRun;
use crate::summary::RunSummary;
use dct_report::junit::{write_junit, JunitCase, JunitOutcome};
use dct_scenario::{
    judge_all, LaunchFacts, Outcome, PhaseFacts, RunFacts, Scenario, ScenarioOutcome, ShiftFacts,
    Verdict,
};
use std::path::Path;

/// The facts a summary holds; bus and deadline counts are added by the caller that has them.
pub fn facts_from_summary(s: &RunSummary) -> RunFacts {
    RunFacts {
        shifts: s
            .shifts
            .iter()
            .map(|x| ShiftFacts {
                from: x.from,
                to: x.to,
                t_start_s: x.t_start_s,
                t_end_s: x.t_end_s,
                duration_s: x.duration_s,
                completed: x.completed,
                torque_interruption: x.torque_interruption,
                clutch_slip_energy_j: x.clutch_slip_energy_j,
                tie_up_nm: x.tie_up_nm,
                quality: x.quality,
            })
            .collect(),
        launches: s
            .launches
            .iter()
            .map(|l| LaunchFacts {
                t_start_s: l.t_start_s,
                t_end_s: l.t_end_s,
                completed: l.completed,
                clutch_slip_energy_j: l.clutch_slip_energy_j,
                quality: l.quality,
            })
            .collect(),
        phases: s
            .phases
            .iter()
            .map(|p| PhaseFacts {
                name: p.name.clone(),
                kind: p.kind.clone(),
                gear: p.gear,
                t0_s: p.t0_s,
                t1_s: p.t1_s,
                rattle_index_w: p.rattle_index_w,
            })
            .collect(),
        max_gear: s
            .phases
            .iter()
            .map(|p| p.gear)
            .chain(std::iter::once(s.final_gear))
            .max()
            .unwrap_or(0),
        ..RunFacts::default()
    }
}

/// Judges the scenario's criteria, writes `verdicts.json` and (when there are criteria)
/// `junit.xml`; returns the verdicts. A scenario without criteria gets an empty list.
pub fn write_verdicts(
    dir: &Path,
    scenario: &Scenario,
    facts: &RunFacts,
) -> anyhow::Result<Vec<Verdict>> {
    let verdicts = judge_all(&scenario.criteria, facts);
    crate::rundir::write_json(&dir.join("verdicts.json"), &verdicts)?;
    if !verdicts.is_empty() {
        let cases: Vec<JunitCase> = verdicts
            .iter()
            .map(|v| JunitCase {
                name: v.name.clone(),
                classname: format!("scenario.{}", scenario.name),
                time_s: 0.0,
                outcome: junit_outcome(v),
            })
            .collect();
        write_junit(&dir.join("junit.xml"), &scenario.name, &cases)?;
    }
    Ok(verdicts)
}

/// How a verdict shows in JUnit: a failure only when the TCU failed (or a required
/// criterion had nothing to judge), an error when the bench invalidated it, skipped when it
/// did not apply or was optional with nothing to judge.
fn junit_outcome(v: &Verdict) -> JunitOutcome {
    let reason = v.reason.clone().unwrap_or_default();
    let figures = format!(
        "{:?}: measured {} against limit {}",
        v.kind,
        v.measured.map_or("nothing".into(), |m| m.to_string()),
        v.limit.map_or("-".into(), |l| l.to_string())
    );
    match v.outcome {
        Outcome::Pass => JunitOutcome::Passed,
        Outcome::Fail => JunitOutcome::Failed {
            message: v.detail.clone(),
            detail: figures,
        },
        Outcome::NotJudged if !v.optional => JunitOutcome::Failed {
            message: format!("NOT JUDGED: {}", v.detail),
            detail: reason,
        },
        Outcome::NotJudged | Outcome::Skipped => JunitOutcome::Skipped {
            message: format!("{}: {reason}", v.detail),
        },
        Outcome::Invalid => JunitOutcome::Error {
            message: format!("INVALID (bench fault): {reason}"),
            detail: format!("{}; {figures}", v.detail),
        },
    }
}

/// The facts of a real-time run: the summary's, plus deadline misses (timing report), E2E
/// errors the bench counted on the TCU's frames, the E2E faults the TCU noticed on the
/// bench's frames (the built-in TCU's own supervision counts; for an external TCU, the
/// times its `TCU_Status` fault flags came up) and the safe state (the watchdog's or the
/// bench fallback's). `timing_relaxed`: why deadline verdicts do not
/// bind (a VM), if they do not.
pub fn realtime_facts(run: &RealtimeRun, timing_relaxed: Option<String>) -> RunFacts {
    let s = &run.summary;
    let bench = s.bus.bench.as_ref();
    let e2e_errors = bench.map_or(0, |b| b.supervision.e2e_errors());
    // The built-in TCU's own count of what it refused; an external TCU only tells through
    // its status flags.
    let builtin_noticed = s.bus.tcu.as_ref().map(|t| t.tcu.supervision.e2e_errors());
    let fallback_safe = bench.map_or(0, |b| b.fallback.safe_events);
    RunFacts {
        deadline_misses: run.timing.deadline_misses,
        e2e_errors,
        tcu_detected_faults: builtin_noticed.unwrap_or(s.tcu_fault_reports),
        entered_safe_state: s.watchdog.safe_state_tick.is_some() || fallback_safe > 0,
        // The watchdog's entry has its tick; the bench fallback's has no time of its own.
        safe_state_at_s: s.watchdog.safe_state_tick.map(|k| k as f64 / s.run.rate_hz),
        bus: true,
        timing_relaxed,
        ..facts_from_summary(&s.run)
    }
}

/// Why deadline verdicts are relaxed in this environment: inside the vcan VM (`DCT_IN_VM=1`,
/// TCG emulation ~40x slower, vCPUs are host threads), or when asked (`--relax-timing`).
pub fn timing_relaxed(asked: bool) -> Option<String> {
    if std::env::var("DCT_IN_VM").is_ok_and(|v| v == "1") {
        Some("DCT_IN_VM=1: qemu TCG VM, deadlines there say nothing about real hardware".into())
    } else if asked {
        Some("--relax-timing: a shared, non-real-time machine".into())
    } else {
        None
    }
}

/// One line per verdict (PASS / FAIL / NOT JUDGED / SKIP / INVALID), for the console.
pub fn verdict_lines(verdicts: &[Verdict]) -> Vec<String> {
    verdicts
        .iter()
        .map(|v| {
            let why = match (&v.outcome, &v.reason) {
                (Outcome::Pass | Outcome::Fail, _) | (_, None) => String::new(),
                (_, Some(r)) => format!(" [{r}]"),
            };
            format!("  {:<10}  {}: {}{why}", v.outcome.label(), v.name, v.detail)
        })
        .collect()
}

/// The scenario's one-line conclusion, for the console.
pub fn conclusion(verdicts: &[Verdict]) -> String {
    let n = |o: Outcome| verdicts.iter().filter(|v| v.outcome == o).count();
    let failing = verdicts.iter().filter(|v| v.fails_scenario()).count();
    match ScenarioOutcome::of(verdicts) {
        ScenarioOutcome::Pass if n(Outcome::Skipped) == verdicts.len() => format!(
            "NOTHING JUDGED: none of the {} criteria applies to this run (see SKIP above)",
            verdicts.len()
        ),
        ScenarioOutcome::Pass => format!(
            "PASS: {} criteria{}",
            verdicts.len(),
            match n(Outcome::Skipped) {
                0 => String::new(),
                k => format!(" ({k} not applicable to this run)"),
            }
        ),
        ScenarioOutcome::Fail => format!(
            "FAILED: {failing} of {} criteria{}",
            verdicts.len(),
            match n(Outcome::Invalid) {
                0 => String::new(),
                k => format!(" ({k} more INVALID: the bench fell silent later in the run)"),
            }
        ),
        ScenarioOutcome::BenchFault => format!(
            "BENCH FAULT: {} of {} criteria INVALID, {} of the bench's own failed; the TCU \
             failed none that could be judged",
            n(Outcome::Invalid),
            verdicts.len(),
            verdicts
                .iter()
                .filter(|v| v.judges == dct_scenario::Judges::Bench && v.fails_scenario())
                .count()
        ),
    }
}
