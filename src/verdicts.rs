//! Verdicts: a run's facts judged against the scenario's criteria, written as `verdicts.json`
//! and `junit.xml` for CI systems.

use crate::summary::RunSummary;
use dct_report::junit::{write_junit, JunitCase, JunitOutcome};
use dct_scenario::{judge_all, PhaseFacts, RunFacts, Scenario, ShiftFacts, Verdict};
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
                duration_s: x.duration_s,
                torque_interruption: x.torque_interruption,
                clutch_slip_energy_j: x.clutch_slip_energy_j,
                tie_up_nm: x.tie_up_nm,
            })
            .collect(),
        phases: s
            .phases
            .iter()
            .map(|p| PhaseFacts {
                name: p.name.clone(),
                kind: p.kind.clone(),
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
                outcome: if v.passed {
                    JunitOutcome::Passed
                } else {
                    JunitOutcome::Failed {
                        message: v.detail.clone(),
                        detail: format!(
                            "{:?}: measured {} against limit {}",
                            v.kind, v.measured, v.limit
                        ),
                    }
                },
            })
            .collect();
        write_junit(&dir.join("junit.xml"), &scenario.name, &cases)?;
    }
    Ok(verdicts)
}
