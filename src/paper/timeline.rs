//! The paper's timeline (Figs. 9-12: when each synchronisation and crossing happens) against
//! the runs with the reference calibration and with the paper-timeline calibration, and what
//! that calibration changed (TCU keys only: the scenarios are the run-ups' own otherwise).

use super::events::phase;
use super::runs::{scenario_path, PaperRuns, RUNUP_A, RUNUP_B, TIMELINE_A, TIMELINE_B};
use crate::summary::RunSummary;
use anyhow::Context;
use std::path::Path;

/// How far from the paper's instant a tuned event may be (s).
pub const TOLERANCE_S: f64 = 0.2;

/// Which end of a phase an event is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    Start,
    End,
}

/// One instant the paper gives.
#[derive(Debug, Clone, Copy)]
pub struct PaperEvent {
    /// "a" or "b".
    pub strategy: &'static str,
    /// Our phase that is the paper's event.
    pub phase: &'static str,
    pub end: End,
    pub paper_s: f64,
    /// Where the paper gives it.
    pub source: &'static str,
}

const fn ev(
    strategy: &'static str,
    phase: &'static str,
    end: End,
    paper_s: f64,
    source: &'static str,
) -> PaperEvent {
    PaperEvent {
        strategy,
        phase,
        end,
        paper_s,
        source,
    }
}

/// The paper's instants. Fig. 9 text: 2nd's synchronisation at 2 s, 3rd's pre-selection
/// around 4.3 s, Cl1 fully engaged at about 4.9 s, 4th synchronised at about 7.7 s, Cl2's
/// engagement at 8.1 s; Fig. 10: (b)'s 1-2 engagement at about 2.3 s; Figs. 11-12 text: the
/// crossings 2.3-2.6 s, 4.6-4.9 s and 8.0-8.3 s.
pub const PAPER_EVENTS: [PaperEvent; 12] = [
    ev("a", "synchronising 2", End::Start, 2.0, "Fig. 9"),
    ev("a", "crossing 1-2", End::Start, 2.3, "Fig. 11"),
    ev("a", "crossing 1-2", End::End, 2.6, "Fig. 11"),
    ev("a", "synchronising 3", End::Start, 4.3, "Fig. 9"),
    ev("a", "crossing 2-3", End::Start, 4.6, "Figs. 9, 12"),
    ev("a", "crossing 2-3", End::End, 4.9, "Figs. 9, 12"),
    ev("a", "synchronising 4", End::Start, 7.7, "Figs. 9-10"),
    ev("a", "crossing 3-4", End::Start, 8.0, "Figs. 9-10, 12"),
    ev("a", "crossing 3-4", End::End, 8.3, "Figs. 9-10, 12"),
    ev("b", "crossing 1-2", End::Start, 2.3, "Fig. 10"),
    ev("b", "crossing 2-3", End::Start, 4.6, "Fig. 12"),
    ev("b", "crossing 3-4", End::Start, 8.0, "Fig. 12"),
];

/// One event: the paper's instant and ours with each calibration.
#[derive(Debug, Clone)]
pub struct EventRow {
    pub event: PaperEvent,
    pub reference_s: Option<f64>,
    pub timeline_s: Option<f64>,
}

impl EventRow {
    /// Our instant minus the paper's, with the paper-timeline calibration.
    pub fn timeline_off_s(&self) -> Option<f64> {
        self.timeline_s.map(|t| t - self.event.paper_s)
    }
    pub fn reference_off_s(&self) -> Option<f64> {
        self.reference_s.map(|t| t - self.event.paper_s)
    }
}

/// A TCU key the paper-timeline calibration sets otherwise than the reference one.
#[derive(Debug, Clone, PartialEq)]
pub struct TunedKey {
    pub key: String,
    pub reference: String,
    pub timeline: String,
}

/// The timeline section's data.
#[derive(Debug, Clone)]
pub struct Timeline {
    pub events: Vec<EventRow>,
    /// The calibration files compared.
    pub reference_file: String,
    pub timeline_file: String,
    pub tuned: Vec<TunedKey>,
    /// Keys in which the timeline scenarios differ from the run-ups (besides name,
    /// description and tcu_config): empty when only the calibration was tuned.
    pub scenario_differences: Vec<String>,
}

fn instant(s: &RunSummary, e: &PaperEvent) -> Option<f64> {
    phase(s, e.phase).map(|p| match e.end {
        End::Start => p.t0_s,
        End::End => p.t1_s,
    })
}

fn table(path: &Path) -> anyhow::Result<toml::Table> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    text.parse::<toml::Table>()
        .with_context(|| format!("{}: not TOML", path.display()))
}

/// The keys (dotted) whose values differ between two tables, each side's value as TOML text.
fn differences(a: &toml::Table, b: &toml::Table, skip: &[&str]) -> Vec<TunedKey> {
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    let text =
        |v: Option<&toml::Value>| v.map_or_else(|| "(absent)".to_string(), |v| v.to_string());
    keys.into_iter()
        .filter(|k| !skip.contains(&k.as_str()) && a.get(*k) != b.get(*k))
        .map(|k| TunedKey {
            key: k.clone(),
            reference: text(a.get(k)),
            timeline: text(b.get(k)),
        })
        .collect()
}

/// The calibration file a scenario names, relative to the scenario.
fn calibration_of(scenario: &Path, doc: &toml::Table) -> anyhow::Result<std::path::PathBuf> {
    let name = doc
        .get("tcu_config")
        .and_then(toml::Value::as_str)
        .with_context(|| format!("{}: no tcu_config", scenario.display()))?;
    Ok(scenario.parent().unwrap_or(Path::new(".")).join(name))
}

impl Timeline {
    pub fn of(runs: &PaperRuns, configs: &Path) -> anyhow::Result<Timeline> {
        let events = PAPER_EVENTS
            .iter()
            .map(|e| {
                let (reference, tuned) = if e.strategy == "a" {
                    (runs.a.summary(), runs.timeline_a.summary())
                } else {
                    (runs.b.summary(), runs.timeline_b.summary())
                };
                EventRow {
                    event: *e,
                    reference_s: instant(reference, e),
                    timeline_s: instant(tuned, e),
                }
            })
            .collect();
        let mut scenario_differences = Vec::new();
        let mut files = None;
        for (base, tuned) in [(RUNUP_A, TIMELINE_A), (RUNUP_B, TIMELINE_B)] {
            let (bp, tp) = (scenario_path(configs, base), scenario_path(configs, tuned));
            let (bd, td) = (table(&bp)?, table(&tp)?);
            for d in differences(&bd, &td, &["name", "description", "tcu_config"]) {
                scenario_differences.push(format!("{tuned}: {}", d.key));
            }
            files.get_or_insert((calibration_of(&bp, &bd)?, calibration_of(&tp, &td)?));
        }
        let (reference_file, timeline_file) = files.context("no run-up scenario")?;
        let tuned = differences(&table(&reference_file)?, &table(&timeline_file)?, &[]);
        let short = |p: &Path| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into())
        };
        Ok(Timeline {
            events,
            reference_file: short(&reference_file),
            timeline_file: short(&timeline_file),
            tuned,
            scenario_differences,
        })
    }

    /// The largest |ours - paper| with the paper-timeline calibration; `None` when an event
    /// is missing from its run.
    pub fn worst_timeline_off_s(&self) -> Option<f64> {
        self.events
            .iter()
            .map(|e| e.timeline_off_s().map(f64::abs))
            .try_fold(0.0f64, |w, o| o.map(|o| w.max(o)))
    }

    /// The same with the reference calibration.
    pub fn worst_reference_off_s(&self) -> Option<f64> {
        self.events
            .iter()
            .map(|e| e.reference_off_s().map(f64::abs))
            .try_fold(0.0f64, |w, o| o.map(|o| w.max(o)))
    }
}
