//! The one way time enters the executive: [`dct_clock::Clock`], a monotonic clock that can
//! sleep until an absolute instant. [`MonotonicClock`] is the real one (CLOCK_MONOTONIC);
//! [`ManualClock`] is driven by hand so that every piece of loop and watchdog logic is tested
//! without a single real-time assertion. Re-exported from `dct-clock`, which the bus shares.

pub use dct_clock::{Clock, ManualClock, MonotonicClock, WallClock};
