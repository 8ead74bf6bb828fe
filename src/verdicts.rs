//! Verdicts: a run's facts judged against the scenario's criteria, written as `verdicts.json`
//! and `junit.xml` for CI systems.

use crate::realtime::RealtimeRun;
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
                outcome: if let Some(why) = &v.skipped {
                    JunitOutcome::Skipped {
                        message: why.clone(),
                    }
                } else if v.passed {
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

/// One line per verdict (PASS / FAIL / SKIP), for the console.
pub fn verdict_lines(verdicts: &[Verdict]) -> Vec<String> {
    verdicts
        .iter()
        .map(|v| match &v.skipped {
            Some(why) => format!("  SKIP  {}: {why}", v.name),
            None => format!(
                "  {}  {}: {}",
                if v.passed { "PASS" } else { "FAIL" },
                v.name,
                v.detail
            ),
        })
        .collect()
}
