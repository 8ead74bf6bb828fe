//! Replay: re-simulate a recorded real-time run from its config and input journal, as fast as
//! the machine allows, and check every tick's digest (docs/design.md, "Determinism contract").
//! Both sides step the same [`PlantCore`] (crate::plant_core).

pub use crate::bench_side::{bench_frames_for, BenchSide};
use crate::journal::{Journal, JOURNAL_FILE};
pub use crate::plant_core::{CoreTick, PlantCore};
pub use crate::run_config::{RecordedConfig, RunConfig, RunSetup, CONFIG_FILE};
use crate::tick_record::TickRecord;
use dct_scenario::Scenario;
use serde::Serialize;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{what}: {why}")]
    Input { what: String, why: String },
    #[error(transparent)]
    Journal(#[from] crate::journal::JournalError),
    #[error(
        "the journal is incomplete ({dropped} records dropped on a full queue during the run): \
         it cannot be replayed"
    )]
    Incomplete { dropped: u64 },
}

/// The first tick whose digest differs.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Mismatch {
    pub tick: u64,
    pub recorded: u64,
    pub replayed: u64,
    /// The first field of the tick record whose fingerprint differs (None: no fingerprint
    /// differs, a 1 in 256 chance per differing field).
    pub field: Option<String>,
}

/// What a replay found.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayOutcome {
    pub ticks: u64,
    pub frames: usize,
    pub safe_state_tick: Option<u64>,
    pub first_mismatch: Option<Mismatch>,
    pub wall_s: f64,
    /// The journal has no end line (the run was killed): the ticks it has were checked.
    pub truncated: bool,
}

impl ReplayOutcome {
    pub fn matched(&self) -> bool {
        self.first_mismatch.is_none()
    }
}

/// Re-simulates a run from `config` and `journal` with the bench side `bench`; stops at the
/// first differing tick.
pub fn replay_journal<B: BenchSide>(
    config: &RecordedConfig,
    journal: &Journal,
    bench: B,
) -> Result<ReplayOutcome, ReplayError> {
    if let Some(end) = journal.end {
        if end.dropped > 0 {
            return Err(ReplayError::Incomplete {
                dropped: end.dropped,
            });
        }
        if end.ticks != journal.digests.len() as u64 {
            return Err(ReplayError::Input {
                what: JOURNAL_FILE.into(),
                why: format!(
                    "the end line says {} ticks, the journal has digests of {}",
                    end.ticks,
                    journal.digests.len()
                ),
            });
        }
    }
    check_fields(journal)?;
    let started = std::time::Instant::now();
    let mut core = PlantCore::new(&config.scenario, bench).map_err(|why| ReplayError::Input {
        what: CONFIG_FILE.into(),
        why,
    })?;
    let mut frames = journal.frames.iter().peekable();
    let mut first_mismatch = None;
    let mut ticks = 0;
    for (k, &recorded) in journal.digests.iter().enumerate() {
        let k = k as u64;
        while let Some((_, f)) = frames.next_if(|(t, _)| *t == k) {
            core.apply(k, f);
        }
        if journal.safe_state_tick == Some(k) {
            core.enter_safe_state();
        }
        let step = core.step(k);
        ticks = k + 1;
        let replayed = core.record(k, &step).digest();
        if replayed.whole != recorded {
            let field = replayed
                .first_differing_field(journal.fingerprints_of(k))
                .map(|i| TickRecord::field_names()[i].clone());
            first_mismatch = Some(Mismatch {
                tick: k,
                recorded,
                replayed: replayed.whole,
                field,
            });
            break;
        }
    }
    if first_mismatch.is_none() {
        if let Some((t, _)) = frames.next() {
            return Err(ReplayError::Input {
                what: JOURNAL_FILE.into(),
                why: format!(
                    "a frame is stamped tick {t}, after the last tick with a digest ({})",
                    journal.digests.len()
                ),
            });
        }
    }
    Ok(ReplayOutcome {
        ticks,
        frames: journal.frames.len(),
        safe_state_tick: journal.safe_state_tick,
        first_mismatch,
        wall_s: started.elapsed().as_secs_f64(),
        truncated: journal.end.is_none(),
    })
}

/// The journal's records must have this bench's fields, in this order.
fn check_fields(journal: &Journal) -> Result<(), ReplayError> {
    let ours = TickRecord::field_names();
    if journal.field_names == ours {
        return Ok(());
    }
    let first = journal
        .field_names
        .iter()
        .zip(ours)
        .position(|(a, b)| a != b)
        .unwrap_or(journal.field_names.len().min(ours.len()));
    Err(ReplayError::Input {
        what: JOURNAL_FILE.into(),
        why: format!(
            "its tick record has {} fields, this bench's {} (first difference at field {first}: \
             {:?} recorded, {:?} here): recorded by another version of dct-bench",
            journal.field_names.len(),
            ours.len(),
            journal.field_names.get(first),
            ours.get(first)
        ),
    })
}

/// Replays the run in `dir` (config.json + journal.txt) with the bench side `make_bench`
/// builds for its scenario.
pub fn replay_run_dir<B, F>(dir: &Path, make_bench: F) -> Result<ReplayOutcome, ReplayError>
where
    B: BenchSide,
    F: FnOnce(&Scenario) -> Result<B, String>,
{
    let config = RecordedConfig::read(dir)?;
    let journal = Journal::read(&dir.join(JOURNAL_FILE))?;
    let bench = make_bench(&config.scenario).map_err(|why| ReplayError::Input {
        what: "bench side".into(),
        why,
    })?;
    replay_journal(&config, &journal, bench)
}
