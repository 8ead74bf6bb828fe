//! dct-clock: the one way time enters the bench.
//! A [`Clock`] reads monotonic nanoseconds and waits for absolute deadlines; the executive,
//! the bus's link threads, the TCU node and real-time runs all take one, so tests drive them by hand.
//!
//! - [`MonotonicClock`]: CLOCK_MONOTONIC (arbitrary epoch), for loops that only measure.
//! - [`WallClock`]: nanoseconds since the UNIX epoch, read once at start and advanced by the
//!   monotonic clock (no NTP jumps during a run): bus timestamps and candump logs.
//! - [`ManualClock`]: moves only when told; a sleep jumps to its deadline.

#![forbid(unsafe_code)]

use rustix::thread::clock_nanosleep_absolute;
use rustix::time::{clock_gettime, ClockId, Timespec};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

/// A monotonic time source in nanoseconds with absolute-deadline waiting.
pub trait Clock: Send + Sync {
    /// Current time, ns on this clock's epoch. Never goes backwards.
    fn now_ns(&self) -> u64;

    /// Block until `deadline_ns` (absolute, on this clock). Returns at once if it has passed.
    fn sleep_until_ns(&self, deadline_ns: u64);

    /// Busy-wait until `deadline_ns`; returns the first time read at or after it.
    /// Spinning is what holds a 10 kHz deadline on a noisy machine: no wake-up path.
    fn spin_until_ns(&self, deadline_ns: u64) -> u64 {
        loop {
            let now = self.now_ns();
            if now >= deadline_ns {
                return now;
            }
            std::hint::spin_loop();
        }
    }
}

fn monotonic_ns() -> u64 {
    let ts = clock_gettime(ClockId::Monotonic);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC; an interrupted sleep is restarted (the
/// deadline is absolute, so nothing drifts).
fn sleep_until_monotonic_ns(deadline_ns: u64) {
    let ts = Timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as _,
        tv_nsec: (deadline_ns % 1_000_000_000) as _,
    };
    while let Err(rustix::io::Errno::INTR) = clock_nanosleep_absolute(ClockId::Monotonic, &ts) {}
}

/// CLOCK_MONOTONIC via the vDSO (`clock_gettime`, no system call on a TSC clocksource)
/// and `clock_nanosleep(TIMER_ABSTIME)` for the sleep part of a wait.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl MonotonicClock {
    pub fn new() -> Self {
        MonotonicClock
    }
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
    fn sleep_until_ns(&self, deadline_ns: u64) {
        sleep_until_monotonic_ns(deadline_ns);
    }
}

/// `t` as nanoseconds since the UNIX epoch (CLOCK_REALTIME: the clock of the kernel's socket
/// timestamps and of candump logs); 0 before the epoch.
pub fn unix_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Nanoseconds since the UNIX epoch: the wall time read once at start, advanced by the
/// monotonic clock, so that periods and outage durations stay honest when NTP steps the
/// wall clock during a run. candump logs are stamped with it.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    start_monotonic_ns: u64,
    start_wall_ns: u64,
}

impl WallClock {
    pub fn new() -> Self {
        WallClock {
            start_monotonic_ns: monotonic_ns(),
            start_wall_ns: unix_ns(SystemTime::now()),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_ns(&self) -> u64 {
        self.start_wall_ns + (monotonic_ns() - self.start_monotonic_ns)
    }
    fn sleep_until_ns(&self, deadline_ns: u64) {
        let monotonic = deadline_ns.saturating_sub(self.start_wall_ns) + self.start_monotonic_ns;
        sleep_until_monotonic_ns(monotonic);
    }
}

/// A clock that moves only when told to. Sleeping and spinning jump straight to the
/// target (plus an optional wake latency the test sets), so a loop driven by it runs
/// as fast as the CPU allows and every timing it records is exactly what the test chose.
///
/// Clones share the same time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    inner: Arc<ManualInner>,
}

#[derive(Debug, Default)]
struct ManualInner {
    now_ns: AtomicU64,
    /// Added to every sleep's wake-up: a simulated late wake, ns.
    wake_latency_ns: AtomicU64,
}

impl ManualClock {
    pub fn new(start_ns: u64) -> Self {
        let c = ManualClock::default();
        c.set_ns(start_ns);
        c
    }

    /// Move time forward by `dt_ns` (e.g. a task simulating its execution cost).
    pub fn advance_ns(&self, dt_ns: u64) {
        self.inner.now_ns.fetch_add(dt_ns, Ordering::SeqCst);
    }

    /// Set the time; ignored if it would go backwards (the clock is monotonic).
    pub fn set_ns(&self, t_ns: u64) {
        self.inner.now_ns.fetch_max(t_ns, Ordering::SeqCst);
    }

    /// Every later sleep wakes this much after its target, ns.
    pub fn set_wake_latency_ns(&self, latency_ns: u64) {
        self.inner
            .wake_latency_ns
            .store(latency_ns, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.inner.now_ns.load(Ordering::SeqCst)
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        let now = self.now_ns();
        if deadline_ns > now {
            let late = self.inner.wake_latency_ns.load(Ordering::SeqCst);
            self.set_ns(deadline_ns + late);
        }
    }

    fn spin_until_ns(&self, deadline_ns: u64) -> u64 {
        self.set_ns(deadline_ns);
        self.now_ns()
    }
}

/// A borrowed clock (`&C`) and a shared one (`Arc<dyn Clock>`, one instance for every
/// thread) are clocks too.
macro_rules! forward_clock {
    ($($wrapper:ty),*) => {$(
        impl<C: Clock + ?Sized> Clock for $wrapper {
            fn now_ns(&self) -> u64 {
                (**self).now_ns()
            }
            fn sleep_until_ns(&self, deadline_ns: u64) {
                (**self).sleep_until_ns(deadline_ns)
            }
            fn spin_until_ns(&self, deadline_ns: u64) -> u64 {
                (**self).spin_until_ns(deadline_ns)
            }
        }
    )*};
}
forward_clock!(&C, Arc<C>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_never_goes_back_and_sleeps_past_its_target() {
        let c = MonotonicClock::new();
        let a = c.now_ns();
        let b = c.now_ns();
        assert!(b >= a);
        let target = c.now_ns() + 200_000;
        c.sleep_until_ns(target);
        assert!(c.now_ns() >= target, "woke before an absolute deadline");
        let t2 = c.now_ns() + 50_000;
        assert!(c.spin_until_ns(t2) >= t2);
    }

    #[test]
    fn the_wall_clock_is_unix_time_and_sleeps_on_its_own_epoch() {
        let c = WallClock::new();
        let unix_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        // Within a minute of the system's wall time (the two reads are microseconds apart).
        assert!(c.now_ns().abs_diff(unix_ns) < 60_000_000_000);
        let target = c.now_ns() + 300_000;
        c.sleep_until_ns(target);
        assert!(c.now_ns() >= target, "woke before an absolute deadline");
    }

    #[test]
    fn manual_clock_jumps_on_sleep_and_adds_wake_latency() {
        let c = ManualClock::new(1_000);
        c.sleep_until_ns(500); // in the past: no change
        assert_eq!(c.now_ns(), 1_000);
        c.sleep_until_ns(5_000);
        assert_eq!(c.now_ns(), 5_000);
        c.set_wake_latency_ns(70);
        c.sleep_until_ns(6_000);
        assert_eq!(c.now_ns(), 6_070);
        assert_eq!(c.spin_until_ns(7_000), 7_000);
        c.advance_ns(30);
        assert_eq!(c.now_ns(), 7_030);
        c.set_ns(10); // backwards: ignored
        assert_eq!(c.now_ns(), 7_030);
        let shared: Arc<dyn Clock> = Arc::new(c.clone());
        c.advance_ns(1);
        assert_eq!(shared.now_ns(), 7_031);
    }
}
