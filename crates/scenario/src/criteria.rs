//! Acceptance criteria a TCU engineer checks. A scenario lists them in `[[criteria]]`; a run
//! measures the facts ([`RunFacts`]) and every criterion gives a [`Verdict`].
//!
//! Evidence is judged only where the exchange with the TCU was sound: once the bench has
//! fallen silent longer than the TCU tolerates (a [`crate::facts::BenchFault`]), a TCU
//! criterion can still FAIL on what happened before, but can no longer PASS: it is INVALID.

use crate::facts::{RunFacts, ShiftFacts};
use crate::quality::ShiftQuality;
use crate::verdict::{Judges, Outcome, Verdict};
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
    /// Deadline misses of the real-time loop: at most `limit`. Judges the bench.
    MaxDeadlineMisses,
    /// E2E errors (CRC, counter) the bench saw on the TCU's frames: at most `limit`.
    MaxE2eErrors,
    /// E2E faults the TCU reported having noticed: at least `limit` (fault-injection scenarios).
    MinTcuDetectedFaults,
    /// Highest gear reached: at least `limit`.
    MinGearReached,
    /// The bench entered its safe state: `limit` 1 means it must, 0 that it must not.
    SafeState,
    /// Every shift's and launch's peak vehicle jerk (m/s^3): at most `limit`.
    MaxPeakJerkMS3,
    /// Every shift's vehicle-acceleration dip (%, of the acceleration before): at most `limit`.
    MaxAccelerationDipPct,
    /// Every shift's and launch's shuffle amplitude after it (m/s^2): at most `limit`.
    MaxShuffleAmplitudeMS2,
    /// Every shift's and launch's shuffle 1/e decay time (s): at most `limit`.
    MaxShuffleDecayS,
    /// Every shift's and launch's vibration dose value (ISO 2631-1 Wd, m/s^1.75): at most
    /// `limit`.
    #[serde(rename = "max_vdv_m_s1_75")]
    MaxVdvMS175,
    /// Every shift's and launch's oncoming-clutch slip time (s): at most `limit`.
    MaxSlipTimeS,
    /// Every launch's clutch heat (J): at most `limit`.
    MaxLaunchSlipEnergyJ,
    /// The shifts, in order, are exactly `sequence` (e.g. `["1-2", "2-1", "1-2"]`): the
    /// events the scenario exists for.
    ShiftSequence,
}

/// One criterion as the scenario writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriterionSpec {
    pub name: String,
    pub kind: CriterionKind,
    /// Every kind but `shift_sequence` needs one.
    #[serde(default)]
    pub limit: Option<f64>,
    /// For `max_rattle_index_w`: only phases of this kind (`running`, `preselect`, `crossing`...).
    #[serde(default)]
    pub phase: Option<String>,
    /// For `shift_sequence`: the shifts expected, `"FROM-TO"` each.
    #[serde(default)]
    pub sequence: Option<Vec<String>>,
    /// A run with nothing to judge (no shift, no phase of that kind) does not fail the
    /// scenario. Default false: nothing to judge fails.
    #[serde(default)]
    pub optional: bool,
}

/// What a measurement came to before the validity of the evidence is considered.
struct Measured {
    /// `None`: nothing to judge.
    passed: Option<bool>,
    value: Option<f64>,
    detail: String,
    /// The outcome stands even when a bench fault follows (a shift over its limit before
    /// the fault, a gear reached, a sequence completed): later evidence cannot overturn it.
    stands: bool,
}

fn worst<I: Iterator<Item = (f64, String)>>(values: I) -> Option<(f64, String)> {
    values.fold(None, |acc, (v, w)| match acc {
        Some((best, _)) if best >= v => acc,
        _ => Some((v, w)),
    })
}

/// True when `t` lies in the sound part of the run (before the first bench fault).
fn sound(t: f64, valid_until: Option<f64>) -> bool {
    valid_until.is_none_or(|u| t <= u)
}

/// The worst `value` of the completed shifts that ended in the evidence (before `until`).
fn worst_shift(
    f: &RunFacts,
    until: Option<f64>,
    value: fn(&ShiftFacts) -> f64,
) -> Option<(f64, String)> {
    worst(
        f.shifts
            .iter()
            .filter(|s| s.completed && sound(s.t_end_s, until))
            .map(|s| {
                (
                    value(s),
                    format!("shift {}-{} at {:.2} s", s.from, s.to, s.t_start_s),
                )
            }),
    )
}

/// The worst shift-quality `value` of the completed shifts (and launches, if `launches`).
/// Shift quality covers the shuffle watch after the event: judged where that was sound.
fn worst_event_quality(
    f: &RunFacts,
    valid_until: Option<f64>,
    value: fn(&ShiftQuality) -> Option<f64>,
    launches: bool,
) -> Option<(f64, String)> {
    let shifts = f
        .shifts
        .iter()
        .filter(|s| s.completed && sound(s.quality.watched_to_s, valid_until))
        .filter_map(|s| {
            value(&s.quality).map(|v| {
                let at = format!("shift {}-{} at {:.2} s", s.from, s.to, s.t_start_s);
                (v, at)
            })
        });
    let launch = f
        .launches
        .iter()
        .filter(|l| launches && l.completed)
        .filter(|l| sound(l.quality.watched_to_s, valid_until))
        .filter_map(|l| value(&l.quality).map(|v| (v, format!("launch at {:.2} s", l.t_start_s))));
    worst(shifts.chain(launch))
}

/// The largest clutch heat (J) of the completed launches that ended in the sound part.
fn worst_launch_slip_energy(f: &RunFacts, valid_until: Option<f64>) -> Option<(f64, String)> {
    worst(
        f.launches
            .iter()
            .filter(|l| l.completed && sound(l.t_end_s, valid_until))
            .map(|l| {
                let at = format!("launch at {:.2} s", l.t_start_s);
                (l.clutch_slip_energy_j, at)
            }),
    )
}

/// "FROM-TO" to (from, to).
fn parse_shift(s: &str) -> Option<(u8, u8)> {
    let (a, b) = s.split_once('-')?;
    let (a, b): (u8, u8) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
    ((0..=6).contains(&a) && (0..=6).contains(&b) && a != b).then_some((a, b))
}

impl CriterionSpec {
    /// A criterion of `kind` against `limit`, named after its kind, over every phase, not
    /// optional: what a scenario writes as `{ name, kind, limit }`.
    pub fn with_limit(kind: CriterionKind, limit: f64) -> CriterionSpec {
        CriterionSpec {
            name: format!("{kind:?}"),
            kind,
            limit: Some(limit),
            phase: None,
            sequence: None,
            optional: false,
        }
    }

    pub fn validate(&self, at: &str) -> Result<(), (String, String)> {
        let err = |key: &str, msg: String| Err((format!("{at}.{key}"), msg));
        match (self.kind, self.limit) {
            (CriterionKind::ShiftSequence, Some(_)) => {
                return err(
                    "limit",
                    "shift_sequence takes `sequence`, not `limit`".into(),
                )
            }
            (CriterionKind::ShiftSequence, None) => {}
            (_, None) => return err("limit", "missing: this kind needs a limit".into()),
            (_, Some(l)) if !l.is_finite() || l < 0.0 => {
                return err("limit", format!("must be a finite number >= 0, got {l}"))
            }
            (CriterionKind::SafeState, Some(l)) if l != 0.0 && l != 1.0 => {
                return err(
                    "limit",
                    "safe_state takes 1 (must enter) or 0 (must not)".into(),
                )
            }
            _ => {}
        }
        if self.phase.is_some() && self.kind != CriterionKind::MaxRattleIndexW {
            return err("phase", "only max_rattle_index_w filters by phase".into());
        }
        match (&self.sequence, self.kind) {
            (None, CriterionKind::ShiftSequence) => {
                return err("sequence", "missing: e.g. [\"1-2\", \"2-3\"]".into())
            }
            (Some(_), k) if k != CriterionKind::ShiftSequence => {
                return err("sequence", "only shift_sequence takes a sequence".into())
            }
            (Some(seq), _) => {
                for (i, s) in seq.iter().enumerate() {
                    if parse_shift(s).is_none() {
                        return err(
                            &format!("sequence[{i}]"),
                            format!("`{s}` is not a shift: FROM-TO with gears 0..6, e.g. \"1-2\""),
                        );
                    }
                }
            }
            _ => {}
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

    /// Whom the criterion judges: deadline misses are the bench's, the rest the TCU's.
    pub fn judges(&self) -> Judges {
        if self.kind == CriterionKind::MaxDeadlineMisses {
            Judges::Bench
        } else {
            Judges::Tcu
        }
    }

    fn limit(&self) -> f64 {
        self.limit.unwrap_or(0.0)
    }

    /// The verdict of this criterion on a run: skipped when it does not apply (a bus
    /// criterion in lockstep) or is relaxed (deadlines in a VM); INVALID when a bench fault
    /// came before the evidence was complete; judged otherwise.
    pub fn judge(&self, f: &RunFacts) -> Verdict {
        let valid_until = match self.judges() {
            Judges::Tcu => f.valid_until_s(),
            Judges::Bench => None,
        };
        // Evidence ends where the bench latched its safe state: what the TCU did with its
        // clutches open and forks in neutral is no evidence for a PASS.
        let safe_from = match (self.judges(), self.kind) {
            (Judges::Tcu, k) if k != CriterionKind::SafeState => f.safe_state_at_s,
            _ => None,
        };
        let evidence_until = match (valid_until, safe_from) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let mut m = self.measure(f, valid_until, evidence_until);
        if let (Some(t), Some(_)) = (safe_from, m.passed) {
            m.detail
                .push_str(&format!(" (before the safe state at {t:.3} s)"));
        }
        let stands = m.stands;
        let mut v = Verdict {
            name: self.name.clone(),
            kind: self.kind,
            judges: self.judges(),
            outcome: match m.passed {
                Some(true) => Outcome::Pass,
                Some(false) => Outcome::Fail,
                None => Outcome::NotJudged,
            },
            optional: self.optional,
            measured: m.value,
            limit: self.limit,
            detail: m.detail,
            reason: None,
        };
        self.qualify(&mut v, f, valid_until, stands);
        v
    }

    /// Skips `v` where the criterion does not apply or is relaxed, makes it INVALID where a
    /// bench fault came before its evidence was complete (unless `stands`), and says why a
    /// criterion had nothing to judge.
    fn qualify(&self, v: &mut Verdict, f: &RunFacts, valid_until: Option<f64>, stands: bool) {
        if f.faults_not_injected {
            v.outcome = Outcome::Skipped;
            v.reason = Some(
                "not applicable: the scenario's [faults] cannot be injected in lockstep (no bus): \
                 this run is not the one its criteria are about; use `dct-bench run`"
                    .into(),
            );
        } else if self.needs_bus() && !f.bus {
            v.outcome = Outcome::Skipped;
            v.reason =
                Some("not applicable: a lockstep run has no bus and no real-time loop".into());
        } else if self.kind == CriterionKind::MaxDeadlineMisses && f.timing_relaxed.is_some() {
            let why = f.timing_relaxed.as_deref().unwrap_or_default();
            v.reason = Some(format!(
                "timing relaxed ({why}): {}",
                if v.outcome == Outcome::Pass {
                    "within the limit"
                } else {
                    "over the limit, not counted"
                }
            ));
            v.outcome = Outcome::Skipped;
        } else if let Some(fault) = valid_until
            .and_then(|_| f.bench_faults.first())
            .filter(|_| !stands)
        {
            v.outcome = Outcome::Invalid;
            v.reason = Some(format!(
                "the bench fell silent for {:.1} ms at {:.3} s (over the TCU's timeouts: {}); \
                 what the TCU did from then on is the bench's doing, not the TCU's",
                fault.max_lag_ms,
                fault.start_s,
                fault.timeouts_crossed.join(", ")
            ));
        } else if v.outcome == Outcome::NotJudged {
            v.reason = Some(if self.optional {
                "nothing to judge; optional, does not fail the scenario".into()
            } else {
                "nothing to judge: the run never did what this criterion is about, which fails \
                 the scenario (mark it `optional = true` if that is fine)"
                    .into()
            });
        }
    }

    /// An upper limit over the worst of `values` in the sound part of the run.
    fn upper(&self, w: Option<(f64, String)>, what: &str) -> Measured {
        match w {
            Some((v, where_)) => Measured {
                passed: Some(v <= self.limit()),
                value: Some(v),
                detail: format!("worst {what} {v:.4} ({where_}), limit {}", self.limit()),
                // One shift over the limit is a failure whatever comes later.
                stands: v > self.limit(),
            },
            None => Measured {
                passed: None,
                value: None,
                detail: format!("no {what} to judge (nothing happened)"),
                stands: false,
            },
        }
    }

    /// A count against a lower (`at_least`) or upper limit.
    fn count(&self, n: u64, at_least: bool, what: String) -> Measured {
        let v = n as f64;
        Measured {
            passed: Some(if at_least {
                v >= self.limit()
            } else {
                v <= self.limit()
            }),
            value: Some(v),
            detail: what,
            // Whole-run counts, with no time of their own: a bench fault voids them.
            stands: false,
        }
    }

    /// `valid_until`: the first bench fault; `until`: the end of the evidence (that fault or
    /// the safe state, whichever came first).
    fn measure(&self, f: &RunFacts, valid_until: Option<f64>, until: Option<f64>) -> Measured {
        let per_shift = |value: fn(&ShiftFacts) -> f64| worst_shift(f, until, value);
        let per_event = |value: fn(&ShiftQuality) -> Option<f64>, launches: bool| {
            worst_event_quality(f, valid_until, value, launches)
        };
        let limit = self.limit();
        match self.kind {
            CriterionKind::MaxPeakJerkMS3 => self.upper(
                per_event(|q| Some(q.peak_jerk_m_s3), true),
                "peak jerk [m/s^3]",
            ),
            CriterionKind::MaxAccelerationDipPct => self.upper(
                per_event(|q| q.acceleration_dip_pct, false),
                "acceleration dip [%]",
            ),
            CriterionKind::MaxShuffleAmplitudeMS2 => self.upper(
                per_event(|q| Some(q.shuffle_amplitude_m_s2), true),
                "shuffle amplitude [m/s^2]",
            ),
            CriterionKind::MaxShuffleDecayS => self.upper(
                per_event(|q| q.shuffle_decay_s, true),
                "shuffle 1/e decay [s]",
            ),
            CriterionKind::MaxVdvMS175 => {
                self.upper(per_event(|q| Some(q.vdv_m_s1_75), true), "VDV [m/s^1.75]")
            }
            CriterionKind::MaxSlipTimeS => self.upper(
                per_event(|q| Some(q.slip_time_s), true),
                "clutch slip time [s]",
            ),
            CriterionKind::MaxLaunchSlipEnergyJ => self.upper(
                worst_launch_slip_energy(f, valid_until),
                "launch clutch slip energy [J]",
            ),
            CriterionKind::MaxShiftTimeS => {
                self.upper(per_shift(|s| s.duration_s), "shift time [s]")
            }
            CriterionKind::MaxTorqueInterruption => {
                self.upper(per_shift(|s| s.torque_interruption), "torque interruption")
            }
            CriterionKind::MaxClutchSlipEnergyJ => self.upper(
                per_shift(|s| s.clutch_slip_energy_j),
                "clutch slip energy [J]",
            ),
            CriterionKind::MaxTieUpNm => self.upper(per_shift(|s| s.tie_up_nm), "tie-up [N m]"),
            CriterionKind::MaxRattleIndexW => {
                self.upper(self.worst_rattle_index_w(f, until), "rattle index [W]")
            }
            CriterionKind::MaxDeadlineMisses => self.count(
                f.deadline_misses,
                false,
                format!("{} deadline misses, limit {limit}", f.deadline_misses),
            ),
            CriterionKind::MaxE2eErrors => self.count(
                f.e2e_errors,
                false,
                format!(
                    "{} E2E errors on the TCU's frames, limit {limit}",
                    f.e2e_errors
                ),
            ),
            CriterionKind::MinTcuDetectedFaults => self.count(
                f.tcu_detected_faults,
                true,
                format!(
                    "the TCU reported {} detected faults, at least {limit} expected",
                    f.tcu_detected_faults
                ),
            ),
            CriterionKind::MinGearReached => self.min_gear(f, until),
            CriterionKind::SafeState => self.safe_state(f, valid_until),
            CriterionKind::ShiftSequence => self.shift_sequence(f, valid_until, until),
        }
    }

    /// The largest rattle index (W) of the phases (of kind `phase`, if set) that ended in the
    /// evidence.
    fn worst_rattle_index_w(&self, f: &RunFacts, until: Option<f64>) -> Option<(f64, String)> {
        worst(
            f.phases
                .iter()
                .filter(|p| self.phase.as_ref().is_none_or(|k| &p.kind == k))
                .filter(|p| sound(p.t1_s, until))
                .map(|p| (p.rattle_index_w, format!("phase `{}`", p.name))),
        )
    }

    /// The highest gear of the phases that began in the evidence (the run's maximum when all
    /// of it is evidence).
    fn min_gear(&self, f: &RunFacts, until: Option<f64>) -> Measured {
        let limit = self.limit();
        let gear = f
            .phases
            .iter()
            .filter(|p| sound(p.t0_s, until))
            .map(|p| p.gear)
            .chain(until.is_none().then_some(f.max_gear))
            .max()
            .unwrap_or(0);
        Measured {
            passed: Some(f64::from(gear) >= limit),
            value: Some(f64::from(gear)),
            detail: format!("highest gear {gear}, at least {limit} expected"),
            stands: f64::from(gear) >= limit,
        }
    }

    fn safe_state(&self, f: &RunFacts, valid_until: Option<f64>) -> Measured {
        let want = self.limit() == 1.0;
        // Entered where the evidence is sound: at a known time before the first bench fault.
        let entered = match valid_until {
            None => f.entered_safe_state,
            Some(u) => f.safe_state_at_s.is_some_and(|t| t <= u),
        };
        let detail = format!(
            "safe state {}entered{}, {} expected",
            if f.entered_safe_state { "" } else { "not " },
            f.safe_state_at_s
                .map(|t| format!(" at {t:.3} s"))
                .unwrap_or_default(),
            if want { "entry" } else { "none" }
        );
        Measured {
            // Before a bench fault only an entry is evidence either way.
            passed: Some(entered == want),
            value: Some(if f.entered_safe_state { 1.0 } else { 0.0 }),
            detail,
            // An entry before the fault is final; "never entered" holds only for a sound run.
            stands: entered,
        }
    }

    fn shift_sequence(
        &self,
        f: &RunFacts,
        valid_until: Option<f64>,
        until: Option<f64>,
    ) -> Measured {
        let expected = self.sequence.clone().unwrap_or_default();
        let observed: Vec<String> = f
            .shifts
            .iter()
            .filter(|s| sound(s.t_start_s, until))
            .map(ShiftFacts::label)
            .collect();
        let show = |v: &[String]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        // Before a bench fault the shifts seen must begin the expected sequence; after it,
        // what is missing cannot be held against the TCU.
        let passed = match valid_until {
            None => observed == expected,
            Some(_) => expected.starts_with(&observed),
        };
        Measured {
            passed: Some(passed),
            value: Some(observed.len() as f64),
            detail: format!("shifts {}; expected {}", show(&observed), show(&expected)),
            // A wrong shift before the fault is final, and so is the whole sequence done;
            // what came after the fault is the bench's.
            stands: !passed || observed == expected,
        }
    }
}

/// All verdicts of a scenario's criteria on a run.
pub fn judge_all(criteria: &[CriterionSpec], facts: &RunFacts) -> Vec<Verdict> {
    criteria.iter().map(|c| c.judge(facts)).collect()
}

#[cfg(test)]
#[path = "criteria_tests.rs"]
mod tests;
