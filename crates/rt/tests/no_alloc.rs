//! The sim thread's rule, checked: once the loop is built, ticking allocates nothing
//! (the histograms, miss list and latency series are all preallocated and bounded).

use dct_rt::{
    Clock, ManualClock, MonotonicClock, RtConfig, RtShared, TickContext, TickLoop, TickOutcome,
    TickTask,
};

#[global_allocator]
static GLOBAL: dct_testkit::CountingAlloc = dct_testkit::CountingAlloc;

/// Allocations made on this thread while `f` runs.
fn allocations_during(f: impl FnOnce()) -> u64 {
    dct_testkit::allocations_during(f).0
}

struct Work<C: Clock> {
    clock: C,
    cost_ns: u64,
}

impl<C: Clock> TickTask for Work<C> {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        // Every 1000th tick overruns, so misses, catch-up and overflows are exercised.
        let cost = if ctx.tick % 1000 == 999 {
            400_000 // four 10 kHz periods
        } else {
            self.cost_ns
        };
        self.clock.spin_until_ns(ctx.wake_ns + cost);
        TickOutcome::Continue
    }
    fn enter_safe_state(&mut self) {}
}

#[test]
fn the_counter_sees_an_allocation() {
    let n = allocations_during(|| {
        std::hint::black_box(vec![1u8; 16]);
    });
    assert!(n >= 1);
}

#[test]
fn ticking_allocates_nothing_on_the_hand_driven_clock() {
    let clock = ManualClock::new(0);
    let cfg = RtConfig {
        histogram_buckets_us: 200,
        ..RtConfig::default()
    };
    let shared = RtShared::new();
    let mut lp = TickLoop::new(&cfg, clock.clone(), shared.clone()).unwrap();
    let mut task = Work {
        clock: clock.clone(),
        cost_ns: 7_000,
    };
    lp.run_tick(&mut task); // the first tick fixes the schedule
                            // 50 000 ticks: the latency series (2048 points) fills and compacts several times.
    let n = allocations_during(|| {
        for _ in 0..50_000 {
            assert!(lp.run_tick(&mut task).is_none());
        }
    });
    assert_eq!(n, 0, "the tick loop allocated {n} times");
    // ...and the run really did miss and overflow, so those paths were taken.
    assert!(lp.recorder().deadline_misses() >= 50);
    assert!(lp.recorder().cyclic_histogram().overflows >= 50);
}

#[test]
fn ticking_allocates_nothing_on_the_real_clock() {
    let cfg = RtConfig {
        unpaced: true, // no waiting: quick, and no timing is asserted anyway
        ..RtConfig::default()
    };
    let mut lp = TickLoop::new(&cfg, MonotonicClock::new(), RtShared::new()).unwrap();
    let mut task = Work {
        clock: MonotonicClock::new(),
        cost_ns: 1_000,
    };
    lp.run_tick(&mut task);
    let n = allocations_during(|| {
        for _ in 0..5_000 {
            lp.run_tick(&mut task);
        }
    });
    assert_eq!(n, 0, "the tick loop allocated {n} times");
}
