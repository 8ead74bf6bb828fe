//! The outcome of each criterion on a run, and of the whole scenario.
//!
//! Five outcomes, so that a CI reader never mistakes one for another:
//! - `pass` / `fail`: judged on sound evidence;
//! - `not_judged`: the run gave nothing to judge (no shift for a shift-time limit). It fails
//!   the scenario unless the criterion is `optional`: a PASS on nothing is no PASS;
//! - `skipped`: does not apply to this kind of run (bus criteria in lockstep) or is relaxed
//!   (deadlines in the emulated VM);
//! - `invalid`: the bench itself fell silent longer than the TCU tolerates before the evidence
//!   was complete, so what the TCU did next is the bench's artefact: neither PASS nor FAIL.

use crate::criteria::CriterionKind;
use serde::{Deserialize, Serialize};

/// What one criterion came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Pass,
    Fail,
    NotJudged,
    Skipped,
    Invalid,
}

impl Outcome {
    /// The console's word for it.
    pub fn label(self) -> &'static str {
        match self {
            Outcome::Pass => "PASS",
            Outcome::Fail => "FAIL",
            Outcome::NotJudged => "NOT JUDGED",
            Outcome::Skipped => "SKIP",
            Outcome::Invalid => "INVALID",
        }
    }
}

/// Whom a criterion judges: the TCU under test, or the bench itself (its deadlines).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Judges {
    Tcu,
    Bench,
}

/// The verdict of one criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub name: String,
    pub kind: CriterionKind,
    pub judges: Judges,
    pub outcome: Outcome,
    /// A `not_judged` outcome does not fail the scenario.
    pub optional: bool,
    /// The worst value measured (or the count); `None` when nothing was measured.
    pub measured: Option<f64>,
    pub limit: Option<f64>,
    /// What was measured where, in words.
    pub detail: String,
    /// Why it is not a plain pass or fail (skipped, not judged, invalid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl Verdict {
    /// True when this verdict makes the scenario fail on the TCU's account.
    pub fn fails_scenario(&self) -> bool {
        match self.outcome {
            Outcome::Fail => true,
            Outcome::NotJudged => !self.optional,
            _ => false,
        }
    }
}

/// What the whole scenario came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioOutcome {
    /// Every criterion passed (or was skipped, or optional and not judged).
    Pass,
    /// A TCU criterion failed on sound evidence, or a required one had nothing to judge.
    Fail,
    /// No TCU criterion failed, but the bench is at fault: it invalidated TCU verdicts (a
    /// bench fault), or failed its own criteria (deadlines).
    BenchFault,
}

impl ScenarioOutcome {
    /// The outcome of a run with these verdicts.
    pub fn of(verdicts: &[Verdict]) -> ScenarioOutcome {
        let tcu_failed = verdicts
            .iter()
            .any(|v| v.judges == Judges::Tcu && v.fails_scenario());
        let bench_failed = verdicts.iter().any(|v| {
            v.outcome == Outcome::Invalid || (v.judges == Judges::Bench && v.fails_scenario())
        });
        if tcu_failed {
            ScenarioOutcome::Fail
        } else if bench_failed {
            ScenarioOutcome::BenchFault
        } else {
            ScenarioOutcome::Pass
        }
    }
}
