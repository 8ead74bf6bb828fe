//! dct-bench: orchestration of the layers: lockstep runs, real-time runs (the plant on the
//! executive, the TCU on a bus), replay of a run's journal, verdicts and the run directory.
//! The binaries in `src/main.rs` and `src/bin/` are thin shells over this library.

#![forbid(unsafe_code)]

/// The bench side of the bus as the sim thread sees it, and how runs build it.
pub mod bench_side;
/// Campaigns: many lockstep cases from one file, in parallel, resumable, sharded, merged.
pub mod campaign;
/// `dct-bench doctor`: the machine check around `dct_rt::doctor`.
pub mod doctor;
/// A speed-trace driver's tracking and the pedal and brake it applied.
pub mod driver_trace;
/// Bench side of the bus: plant outputs to BENCH frames, TCU frames to plant inputs.
pub mod frames;
/// The input journal and per-tick digests (replay).
pub mod journal;
/// Lockstep runs: plant and reference TCU alternating on one thread in simulated time.
pub mod lockstep;
/// Whether a recording lockstep run fits in memory, checked before it starts.
pub mod memory;
/// `dct-bench paper`: the paper's figures and claims against this bench's runs, in paper.md.
pub mod paper;
/// Phases (the rattle map's rows) and shifts of a run, tick by tick.
pub mod phase_tracker;
/// The plant and the bench side stepped by tick index: shared by real time and replay.
pub mod plant_core;
/// The time plots' data reduced to a bounded min/max envelope as the ticks come.
pub mod plot_envelope;
/// The run's PNG plots.
pub mod plots;
/// Shaft-speed oscillation and shift quality: filters, band RMS, jerk, VDV, shuffle.
pub mod quality;
/// Real-time runs: the sim-thread task on the executive, the built-in TCU on the virtual bus.
pub mod realtime;
/// What a run records per tick for `series.csv` and the plots.
pub mod recording;
/// Replay: re-simulating a real-time run from its journal.
pub mod replay;
/// `config.json` of a real-time run (what replay re-creates the plant from).
pub mod run_config;
/// The run directory: summary, series, resolved config.
pub mod rundir;
/// `series.csv` of a driveline run, row by row.
pub mod series_csv;
/// Shift and launch records with their quality figures.
pub mod shift_tracker;
/// Lockstep runs recorded to disk as they go, in memory independent of their duration.
pub mod streaming;
/// `summary.json`: rattle, shifts, energy.
pub mod summary;
/// What one tick of a real-time run produced (journal digest, series, phases).
pub mod tick_record;
/// Acceptance criteria judged on a run: verdicts.json and junit.xml.
pub mod verdicts;
/// Virtual-time runs: the bench as time master of the step protocol (`run --clock virtual`).
pub mod virtual_time;
