//! dct-bench: orchestration of the layers (lockstep runs, real-time runs, replay) and the run
//! directory. The binaries in `src/main.rs` and `src/bin/` are thin shells over this library.

/// `dct-bench doctor`: the machine check around `dct_rt::doctor`.
pub mod doctor;
/// Bench side of the bus: plant outputs to BENCH frames, TCU frames to plant inputs.
pub mod frames;
/// The input journal and per-tick digests (replay).
pub mod journal;
pub mod lockstep;
pub mod plots;
/// Real-time runs: the sim-thread task on the executive, the built-in TCU on the virtual bus.
pub mod realtime;
/// Replay: re-simulating a real-time run from its journal, and the plant core both share.
pub mod replay;
pub mod rundir;
pub mod summary;
/// Acceptance criteria judged on a run: verdicts.json and junit.xml.
pub mod verdicts;
