//! Where bus timestamps come from: the system clock, or a hand-driven one in tests.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// A source of timestamps in nanoseconds since the UNIX epoch (candump logs use wall time).
pub trait BusClock: Send + Sync {
    fn now_ns(&self) -> u64;
}

/// Wall time read once at start, advanced by the monotonic clock: no jumps from NTP
/// during a run, so periods and outage durations stay honest.
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    start: Instant,
    start_wall_ns: u64,
}

impl SystemClock {
    pub fn new() -> Self {
        let start_wall_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        Self {
            start: Instant::now(),
            start_wall_ns,
        }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl BusClock for SystemClock {
    fn now_ns(&self) -> u64 {
        self.start_wall_ns + self.start.elapsed().as_nanos() as u64
    }
}

/// A clock that moves only when told: lockstep runs and tests.
#[derive(Debug, Default)]
pub struct ManualClock {
    ns: AtomicU64,
}

impl ManualClock {
    pub fn new(start_ns: u64) -> Self {
        Self {
            ns: AtomicU64::new(start_ns),
        }
    }
    pub fn set_ns(&self, ns: u64) {
        self.ns.store(ns, Ordering::Release);
    }
    pub fn advance_ns(&self, ns: u64) {
        self.ns.fetch_add(ns, Ordering::AcqRel);
    }
}

impl BusClock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.ns.load(Ordering::Acquire)
    }
}
