//! dct-bench: orchestration of the layers (lockstep runs, real-time runs, replay) and the run
//! directory. The binaries in `src/main.rs` and `src/bin/` are thin shells over this library.

pub mod lockstep;
pub mod plots;
pub mod rundir;
pub mod summary;
