//! Acceptance criteria a TCU engineer checks, and their verdicts. A scenario lists them in
//! `[[criteria]]`; a run measures the facts (`RunFacts`) and every criterion gives a verdict.

use serde::{Deserialize, Serialize};

/// What a criterion measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriterionKind {
    /// Every shift, request to end of the inertia phase (s): at most `limit`.
    MaxShiftTimeS,
    /// Every shift's output-torque dip, 1 − min/before: at most `limit`.
    MaxTorqueInterruption,
    /// Every shift's clutch heat (J): at most `limit`.
    MaxClutchSlipEnergyJ,
    /// Every phase's rattle index (W) (optionally only phases of kind `phase`): at most `limit`.
    MaxRattleIndexW,
    /// Every shift's clutch tie-up torque (N m): at most `limit`.
    MaxTieUpNm,
    /// Deadline misses of the real-time loop: at most `limit`.
    MaxDeadlineMisses,
    /// E2E errors (CRC, counter) the bench saw on the TCU's frames: at most `limit`.
    MaxE2eErrors,
    /// E2E faults the TCU reported having noticed: at least `limit` (fault-injection scenarios).
    MinTcuDetectedFaults,
    /// Highest gear reached: at least `limit`.
    MinGearReached,
    /// The bench entered its safe state: `limit` 1 means it must, 0 that it must not.
    SafeState,
}

/// One criterion as the scenario writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriterionSpec {
    pub name: String,
    pub kind: CriterionKind,
    pub limit: f64,
    /// For `max_rattle_index_w`: only phases of this kind (`running`, `preselect`, `crossing`...).
    #[serde(default)]
    pub phase: Option<String>,
}

/// A shift as a run measured it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ShiftFacts {
    pub from: u8,
    pub to: u8,
    pub t_start_s: f64,
    pub duration_s: f64,
    pub torque_interruption: f64,
    pub clutch_slip_energy_j: f64,
    pub tie_up_nm: f64,
}

/// A phase as a run measured it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PhaseFacts {
    pub name: String,
    pub kind: String,
    pub rattle_index_w: f64,
}

/// What a run measured, for the verdicts. Lockstep runs have no deadlines and no bus
/// (`bus` false): their bus and timing criteria are skipped, never passed silently.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunFacts {
    pub shifts: Vec<ShiftFacts>,
    pub phases: Vec<PhaseFacts>,
    pub max_gear: u8,
    pub deadline_misses: u64,
    pub e2e_errors: u64,
    pub tcu_detected_faults: u64,
    pub entered_safe_state: bool,
    /// The run had a real-time loop and a bus (`dct-bench run`): deadline, E2E, TCU-fault and
    /// safe-state criteria apply.
    #[serde(default)]
    pub bus: bool,
    /// Why deadline verdicts are not binding on this run (e.g. in the TCG VM); `None`: they
    /// are.
    #[serde(default)]
    pub timing_relaxed: Option<String>,
}

/// The outcome of one criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub name: String,
    pub kind: CriterionKind,
    pub passed: bool,
    /// The worst value measured (or the count).
    pub measured: f64,
    pub limit: f64,
    /// What was measured where, in words.
    pub detail: String,
    /// Not judged, and why (JUnit `<skipped>`); `passed` is then true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

fn worst<I: Iterator<Item = (f64, String)>>(values: I) -> Option<(f64, String)> {
    values.fold(None, |acc, (v, w)| match acc {
        Some((best, _)) if best >= v => acc,
        _ => Some((v, w)),
    })
}

impl CriterionSpec {
    pub fn validate(&self, at: &str) -> Result<(), (String, String)> {
        if !self.limit.is_finite() || self.limit < 0.0 {
            return Err((
                format!("{at}.limit"),
                format!("must be a finite number >= 0, got {}", self.limit),
            ));
        }
        if self.kind == CriterionKind::SafeState && self.limit != 0.0 && self.limit != 1.0 {
            return Err((
                format!("{at}.limit"),
                "safe_state takes 1 (must enter) or 0 (must not)".into(),
            ));
        }
        if self.phase.is_some() && self.kind != CriterionKind::MaxRattleIndexW {
            return Err((
                format!("{at}.phase"),
                "only max_rattle_index_w filters by phase".into(),
            ));
        }
        Ok(())
    }

    /// Criteria that need a bus and a real-time loop (not applicable in lockstep).
    pub fn needs_bus(&self) -> bool {
        matches!(
            self.kind,
            CriterionKind::MaxDeadlineMisses
                | CriterionKind::MaxE2eErrors
                | CriterionKind::MinTcuDetectedFaults
                | CriterionKind::SafeState
        )
    }

    /// The verdict of this criterion on a run: skipped when it does not apply (a bus
    /// criterion in lockstep) or is relaxed (deadlines in a VM), judged otherwise.
    pub fn judge(&self, f: &RunFacts) -> Verdict {
        let mut v = self.measure(f);
        if self.needs_bus() && !f.bus {
            v.passed = true;
            v.skipped = Some(format!(
                "not applicable: a lockstep run has no bus and no real-time loop ({})",
                v.detail
            ));
        } else if self.kind == CriterionKind::MaxDeadlineMisses {
            if let Some(why) = &f.timing_relaxed {
                v.skipped = Some(format!(
                    "timing relaxed ({why}): {}, {}",
                    v.detail,
                    if v.passed {
                        "within the limit"
                    } else {
                        "over the limit, not counted"
                    }
                ));
                v.passed = true;
            }
        }
        v
    }

    fn measure(&self, f: &RunFacts) -> Verdict {
        let per_shift = |value: fn(&ShiftFacts) -> f64| {
            worst(f.shifts.iter().map(|s| {
                (
                    value(s),
                    format!("shift {}-{} at {:.2} s", s.from, s.to, s.t_start_s),
                )
            }))
        };
        let upper = |w: Option<(f64, String)>, what: &str| match w {
            Some((v, where_)) => (
                v <= self.limit,
                v,
                format!("worst {what} {v:.4} ({where_}), limit {}", self.limit),
            ),
            None => (true, 0.0, format!("no {what} to judge (nothing happened)")),
        };
        let (passed, measured, detail) = match self.kind {
            CriterionKind::MaxShiftTimeS => upper(per_shift(|s| s.duration_s), "shift time [s]"),
            CriterionKind::MaxTorqueInterruption => {
                upper(per_shift(|s| s.torque_interruption), "torque interruption")
            }
            CriterionKind::MaxClutchSlipEnergyJ => upper(
                per_shift(|s| s.clutch_slip_energy_j),
                "clutch slip energy [J]",
            ),
            CriterionKind::MaxTieUpNm => upper(per_shift(|s| s.tie_up_nm), "tie-up [N m]"),
            CriterionKind::MaxRattleIndexW => upper(
                worst(
                    f.phases
                        .iter()
                        .filter(|p| self.phase.as_ref().is_none_or(|k| &p.kind == k))
                        .map(|p| (p.rattle_index_w, format!("phase `{}`", p.name))),
                ),
                "rattle index [W]",
            ),
            CriterionKind::MaxDeadlineMisses => {
                let v = f.deadline_misses as f64;
                (
                    v <= self.limit,
                    v,
                    format!(
                        "{} deadline misses, limit {}",
                        f.deadline_misses, self.limit
                    ),
                )
            }
            CriterionKind::MaxE2eErrors => {
                let v = f.e2e_errors as f64;
                (
                    v <= self.limit,
                    v,
                    format!(
                        "{} E2E errors on the TCU's frames, limit {}",
                        f.e2e_errors, self.limit
                    ),
                )
            }
            CriterionKind::MinTcuDetectedFaults => {
                let v = f.tcu_detected_faults as f64;
                (
                    v >= self.limit,
                    v,
                    format!(
                        "the TCU reported {} detected faults, at least {} expected",
                        f.tcu_detected_faults, self.limit
                    ),
                )
            }
            CriterionKind::MinGearReached => {
                let v = f64::from(f.max_gear);
                (
                    v >= self.limit,
                    v,
                    format!(
                        "highest gear {}, at least {} expected",
                        f.max_gear, self.limit
                    ),
                )
            }
            CriterionKind::SafeState => {
                let want = self.limit == 1.0;
                let v = if f.entered_safe_state { 1.0 } else { 0.0 };
                (
                    f.entered_safe_state == want,
                    v,
                    format!(
                        "safe state {}entered, {} expected",
                        if f.entered_safe_state { "" } else { "not " },
                        if want { "entry" } else { "none" }
                    ),
                )
            }
        };
        Verdict {
            name: self.name.clone(),
            kind: self.kind,
            passed,
            measured,
            limit: self.limit,
            detail,
            skipped: None,
        }
    }
}

/// All verdicts of a scenario's criteria on a run.
pub fn judge_all(criteria: &[CriterionSpec], facts: &RunFacts) -> Vec<Verdict> {
    criteria.iter().map(|c| c.judge(facts)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts() -> RunFacts {
        RunFacts {
            shifts: vec![
                ShiftFacts {
                    from: 1,
                    to: 2,
                    t_start_s: 1.5,
                    duration_s: 0.4,
                    torque_interruption: 0.3,
                    clutch_slip_energy_j: 8000.0,
                    tie_up_nm: 20.0,
                },
                ShiftFacts {
                    from: 2,
                    to: 3,
                    t_start_s: 3.5,
                    duration_s: 0.9,
                    torque_interruption: 0.2,
                    clutch_slip_energy_j: 7000.0,
                    tie_up_nm: 5.0,
                },
            ],
            phases: vec![
                PhaseFacts {
                    name: "running 1".into(),
                    kind: "running".into(),
                    rattle_index_w: 0.5,
                },
                PhaseFacts {
                    name: "preselect 2".into(),
                    kind: "preselect".into(),
                    rattle_index_w: 2.0,
                },
            ],
            max_gear: 3,
            deadline_misses: 4,
            e2e_errors: 0,
            tcu_detected_faults: 2,
            entered_safe_state: false,
            bus: true,
            timing_relaxed: None,
        }
    }

    fn spec(kind: CriterionKind, limit: f64) -> CriterionSpec {
        CriterionSpec {
            name: format!("{kind:?}"),
            kind,
            limit,
            phase: None,
        }
    }

    #[test]
    fn upper_limits_judge_the_worst_shift() {
        let v = spec(CriterionKind::MaxShiftTimeS, 0.8).judge(&facts());
        assert!(
            !v.passed && v.measured == 0.9 && v.detail.contains("shift 2-3"),
            "{v:?}"
        );
        assert!(
            spec(CriterionKind::MaxShiftTimeS, 1.0)
                .judge(&facts())
                .passed
        );
        assert!(!spec(CriterionKind::MaxTieUpNm, 10.0).judge(&facts()).passed);
        assert!(
            spec(CriterionKind::MaxClutchSlipEnergyJ, 9000.0)
                .judge(&facts())
                .passed
        );
        assert!(
            !spec(CriterionKind::MaxTorqueInterruption, 0.25)
                .judge(&facts())
                .passed
        );
    }

    #[test]
    fn rattle_index_can_be_limited_to_a_phase_kind() {
        let mut c = spec(CriterionKind::MaxRattleIndexW, 1.0);
        assert!(!c.judge(&facts()).passed);
        c.phase = Some("running".into());
        assert!(c.judge(&facts()).passed);
    }

    #[test]
    fn counts_gears_and_safe_state() {
        assert!(
            !spec(CriterionKind::MaxDeadlineMisses, 3.0)
                .judge(&facts())
                .passed
        );
        assert!(
            spec(CriterionKind::MaxE2eErrors, 0.0)
                .judge(&facts())
                .passed
        );
        assert!(
            spec(CriterionKind::MinTcuDetectedFaults, 1.0)
                .judge(&facts())
                .passed
        );
        assert!(
            !spec(CriterionKind::MinGearReached, 4.0)
                .judge(&facts())
                .passed
        );
        assert!(!spec(CriterionKind::SafeState, 1.0).judge(&facts()).passed);
        assert!(spec(CriterionKind::SafeState, 0.0).judge(&facts()).passed);
    }

    #[test]
    fn bus_criteria_are_skipped_in_lockstep_and_deadlines_when_relaxed() {
        let mut f = facts();
        f.bus = false;
        f.e2e_errors = 5;
        let v = spec(CriterionKind::MaxE2eErrors, 0.0).judge(&f);
        assert!(
            v.passed && v.skipped.as_deref().is_some_and(|s| s.contains("lockstep")),
            "{v:?}"
        );
        let v = spec(CriterionKind::MaxShiftTimeS, 0.8).judge(&f);
        assert!(!v.passed && v.skipped.is_none(), "{v:?}");
        let mut f = facts();
        f.timing_relaxed = Some("in the VM".into());
        let v = spec(CriterionKind::MaxDeadlineMisses, 3.0).judge(&f);
        assert!(
            v.passed
                && v.skipped
                    .as_deref()
                    .is_some_and(|s| s.contains("in the VM")),
            "{v:?}"
        );
        // Relaxing timing leaves the other bus criteria binding.
        f.e2e_errors = 1;
        assert!(!spec(CriterionKind::MaxE2eErrors, 0.0).judge(&f).passed);
    }

    #[test]
    fn nothing_to_judge_passes_and_says_so() {
        let v = spec(CriterionKind::MaxShiftTimeS, 0.1).judge(&RunFacts::default());
        assert!(v.passed && v.detail.contains("nothing happened"));
    }

    #[test]
    fn bad_specs_are_refused() {
        assert!(spec(CriterionKind::MaxShiftTimeS, -1.0)
            .validate("criteria[0]")
            .is_err());
        assert!(spec(CriterionKind::SafeState, 0.5)
            .validate("criteria[0]")
            .is_err());
        let mut c = spec(CriterionKind::MaxShiftTimeS, 1.0);
        c.phase = Some("running".into());
        assert_eq!(
            c.validate("criteria[2]").unwrap_err().0,
            "criteria[2].phase"
        );
    }
}
