//! Where bus timestamps come from: the bench's one [`Clock`] (`dct-clock`). Links and the
//! virtual bus stamp frames with [`Clock::now_ns`]; candump logs want UNIX time, which
//! [`SystemClock`] (the wall-anchored [`dct_clock::WallClock`]) gives.

pub use dct_clock::{unix_ns, Clock, ManualClock, WallClock};

/// The clock buses use by default: nanoseconds since the UNIX epoch, read once at start and
/// advanced by the monotonic clock.
pub type SystemClock = WallClock;
