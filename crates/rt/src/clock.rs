//! The one way time enters the executive: a monotonic clock that can sleep until an
//! absolute instant. [`MonotonicClock`] is the real one (CLOCK_MONOTONIC); [`ManualClock`]
//! is driven by hand so that every piece of loop and watchdog logic is tested without a
//! single real-time assertion.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A monotonic time source in nanoseconds with absolute-deadline waiting.
pub trait Clock: Send + Sync {
    /// Current time, ns on this clock's (arbitrary) epoch. Never goes backwards.
    fn now_ns(&self) -> u64;

    /// Block until `deadline_ns` (absolute). Returns at once if it has passed.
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

/// CLOCK_MONOTONIC via the vDSO (`clock_gettime`, no system call on a TSC clocksource)
/// and `clock_nanosleep(TIMER_ABSTIME)` for the sleep part of the wait.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl MonotonicClock {
    pub fn new() -> Self {
        MonotonicClock
    }
}

fn timespec_from_ns(t_ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    }
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on
        // Linux, so the call cannot fail (its only errors are EFAULT/EINVAL).
        unsafe {
            libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
        }
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        let ts = timespec_from_ns(deadline_ns);
        loop {
            // SAFETY: `ts` is a valid timespec; with TIMER_ABSTIME the remainder pointer
            // is unused and may be null.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            // An absolute sleep interrupted by a signal is simply restarted.
            if rc != libc::EINTR {
                return;
            }
        }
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

/// `&C` is a clock too, so a run can borrow one.
impl<C: Clock + ?Sized> Clock for &C {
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
        let shared = c.clone();
        shared.advance_ns(1);
        assert_eq!(c.now_ns(), 7_031);
    }
}
