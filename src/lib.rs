//! dct-bench: orchestration of the layers (lockstep runs, real-time runs, replay).
//! The binaries in `src/main.rs` and `src/bin/` are thin shells over this library.
