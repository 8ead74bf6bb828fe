//! The measured part of the doctor: the spin floor (a thread with the loop's privileges
//! that only reads the clock) and a probe that runs a task on the executive itself
//! ([`crate::run`]: the same tick loop, wait, privileges, watchdog and stall sampler as a
//! bench run), counting the stalls it sees.

use serde::{Deserialize, Serialize};

use crate::attribution::StallCause;
use crate::clock::{Clock, MonotonicClock};
use crate::config::{RtConfig, Scheduler};
use crate::error::RtError;
use crate::shared::RtShared;
use crate::tick_loop::{TickContext, TickOutcome, TickTask};

/// What a thread that does nothing but read the clock loses on the CPU.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SpinFloor {
    pub duration_s: f64,
    pub interval_us: f64,
    /// Whole intervals in the duration.
    pub periods: u64,
    /// Gaps of at least one interval between two clock reads.
    pub gaps_ge_interval: u64,
    pub gaps_ge_1ms: u64,
    pub gaps_ge_10ms: u64,
    /// Whole intervals inside the gaps: deadlines no loop on this CPU could have met.
    pub lost_periods: u64,
    /// lost_periods / periods.
    pub miss_rate: f64,
    pub max_gap_us: f64,
    pub sched_fifo: bool,
    pub mlockall: bool,
    pub cpu: Option<usize>,
}

/// Spins on the clock for `duration_s` and records every gap of `interval_us` or more.
pub fn spin_on_clock(duration_s: f64, interval_us: f64) -> SpinFloor {
    let clock = MonotonicClock::new();
    let interval_ns = (interval_us * 1e3).max(1.0) as u64;
    let end = clock.now_ns() + (duration_s * 1e9) as u64;
    let mut f = SpinFloor {
        duration_s,
        interval_us,
        periods: (duration_s * 1e6 / interval_us).floor() as u64,
        ..SpinFloor::default()
    };
    let mut max_gap_ns = 0;
    let mut prev = clock.now_ns();
    while prev < end {
        let now = clock.now_ns();
        let gap = now.saturating_sub(prev);
        prev = now;
        if gap >= interval_ns {
            f.gaps_ge_interval += 1;
            f.lost_periods += gap / interval_ns;
            f.gaps_ge_1ms += u64::from(gap >= 1_000_000);
            f.gaps_ge_10ms += u64::from(gap >= 10_000_000);
        }
        max_gap_ns = u64::max(max_gap_ns, gap);
    }
    f.max_gap_us = max_gap_ns as f64 / 1e3;
    f.miss_rate = if f.periods == 0 {
        0.0
    } else {
        f.lost_periods as f64 / f.periods as f64
    };
    f
}

/// [`spin_on_clock`] on a thread of its own with `cfg`'s privileges (SCHED_FIFO at its
/// priority, mlockall, pinned to its CPU), at `cfg`'s wall period.
pub fn spin_floor(cfg: &RtConfig, duration_s: f64) -> Result<SpinFloor, RtError> {
    let mut cfg = cfg.clone();
    // The floor is a FIFO thread even when the loop would be SCHED_DEADLINE: a spinning
    // deadline thread is throttled by its own runtime.
    cfg.scheduler = Some(Scheduler::Fifo);
    let interval_us = cfg.wall_period_ns() / 1e3;
    std::thread::Builder::new()
        .name("dct-spin-floor".into())
        .spawn(move || {
            let g = crate::sched::apply_to_current_thread(&cfg);
            let mut f = spin_on_clock(duration_s, interval_us);
            f.sched_fifo = g.sched_fifo.granted;
            f.mlockall = g.mlockall.granted;
            f.cpu = g.cpu;
            f
        })
        .map_err(|source| RtError::Spawn {
            thread: "spin floor",
            source,
        })?
        .join()
        .map_err(|_| RtError::ThreadPanicked("spin floor"))
}

/// Stretches of ticks that started a period or more late, by their worst lag.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StallCounts {
    pub ge_period: u64,
    pub ge_1ms: u64,
    /// At or above the stall the TCU tolerates ([`super::TcuLimit`]): the TCU may then time
    /// a bench frame out, as the run's stall detector would say (a bench fault).
    #[serde(alias = "ge_tcu_timeout")]
    pub ge_tcu_limit: u64,
}

/// Wraps the probe's task and counts stalls from each tick's lag (counters only: the
/// sim thread's no-allocation rule holds).
pub struct ProbeTask<T> {
    inner: T,
    period_ns: u64,
    limit_ns: u64,
    open_max_ns: Option<u64>,
    counts: StallCounts,
}

impl<T: TickTask> ProbeTask<T> {
    /// `tolerated_lag_us`: the stall the TCU tolerates (None: no limit).
    pub fn new(inner: T, cfg: &RtConfig, tolerated_lag_us: Option<f64>) -> Self {
        ProbeTask {
            inner,
            period_ns: cfg.wall_period_ns().round().max(1.0) as u64,
            limit_ns: tolerated_lag_us.map_or(u64::MAX, |t| (t * 1e3) as u64),
            open_max_ns: None,
            counts: StallCounts::default(),
        }
    }

    fn close(&mut self) {
        if let Some(m) = self.open_max_ns.take() {
            self.counts.ge_period += 1;
            self.counts.ge_1ms += u64::from(m >= 1_000_000);
            self.counts.ge_tcu_limit += u64::from(m >= self.limit_ns);
        }
    }

    pub fn counts(&mut self) -> StallCounts {
        self.close();
        self.counts
    }
}

impl<T: TickTask> TickTask for ProbeTask<T> {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        if ctx.lag_ns >= self.period_ns {
            let m = self.open_max_ns.get_or_insert(0);
            *m = (*m).max(ctx.lag_ns);
        } else {
            self.close();
        }
        self.inner.tick(ctx)
    }
    fn enter_safe_state(&mut self) {
        self.inner.enter_safe_state();
    }
    fn queue_overflows(&self) -> u64 {
        self.inner.queue_overflows()
    }
}

/// One probe at one rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    pub rate_hz: u32,
    pub duration_s: f64,
    /// `fifo` or `deadline`, and the wait: the spin margin of each period, us.
    pub scheduler: Scheduler,
    pub spin_margin_us: f64,
    pub ticks: u64,
    pub deadline_misses: u64,
    pub miss_rate: f64,
    pub wake_p99_us: f64,
    pub wake_p999_us: f64,
    pub wake_max_us: f64,
    pub exec_p50_us: f64,
    pub exec_p99_us: f64,
    /// The longest stall: the loop's largest lag, us.
    pub max_lag_us: f64,
    pub stalls: StallCounts,
    /// Real-time class granted (SCHED_FIFO or SCHED_DEADLINE), mlockall, the CPU.
    pub realtime: bool,
    pub mlockall: bool,
    pub cpu: Option<usize>,
    /// What the machine showed about the longest stall.
    pub longest_stall: Option<StallCause>,
    /// The executive's set-up warnings (RT throttling under a spinning loop ...).
    pub warnings: Vec<String>,
}

/// Runs `task` on the executive with `cfg` for `duration_s` (wall) and reads its report.
pub fn probe<T: TickTask + Send>(
    task: T,
    cfg: &RtConfig,
    duration_s: f64,
    tolerated_lag_us: Option<f64>,
) -> Result<Probe, RtError> {
    let mut cfg = cfg.clone();
    cfg.unpaced = false;
    cfg.max_ticks = Some((duration_s * 1e9 / cfg.wall_period_ns()).round().max(1.0) as u64);
    // The probe only measures: misses are counted, nothing else happens.
    for p in [
        &mut cfg.watchdog.deadline_miss.policy,
        &mut cfg.watchdog.consecutive_misses.policy,
        &mut cfg.watchdog.heartbeat_stall.policy,
        &mut cfg.watchdog.silent_tcu.policy,
    ] {
        *p = crate::config::Policy::Count;
    }
    let wrapped = ProbeTask::new(task, &cfg, tolerated_lag_us);
    let out = crate::run(wrapped, MonotonicClock::new(), &cfg, RtShared::new())?;
    let mut task = out.task;
    let r = out.report;
    let g = &r.grants;
    Ok(Probe {
        rate_hz: cfg.rate_hz,
        duration_s: r.wall_duration_s,
        scheduler: if g.sched_deadline.granted {
            Scheduler::Deadline
        } else {
            Scheduler::Fifo
        },
        spin_margin_us: r.spin_margin_us,
        ticks: r.ticks,
        deadline_misses: r.deadline_misses,
        miss_rate: r.miss_rate,
        wake_p99_us: r.wake_latency_us.p99,
        wake_p999_us: r.wake_latency_us.p999,
        wake_max_us: r.wake_latency_us.max,
        exec_p50_us: r.exec_us.p50,
        exec_p99_us: r.exec_us.p99,
        max_lag_us: r.max_lag_us,
        stalls: task.counts(),
        realtime: g.sched_fifo.granted || g.sched_deadline.granted,
        mlockall: g.mlockall.granted,
        cpu: g.cpu,
        longest_stall: r.stalls.longest.clone(),
        warnings: r.warnings.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use crate::tick_loop::TickLoop;

    struct Cost(ManualClock, u64);
    impl TickTask for Cost {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            // Tick 10 takes 2 ms, tick 100 takes 8 ms; the rest 10 us.
            let ns = match ctx.tick {
                10 => 2_000_000,
                100 => 8_000_000,
                _ => 10_000,
            };
            self.0.advance_ns(ns);
            self.1 += 1;
            TickOutcome::Continue
        }
        fn enter_safe_state(&mut self) {}
    }

    #[test]
    fn stalls_are_counted_once_each_by_their_worst_lag() {
        let clock = ManualClock::new(0);
        let cfg = RtConfig {
            max_ticks: Some(400),
            ..RtConfig::default()
        };
        let mut task = ProbeTask::new(Cost(clock.clone(), 0), &cfg, Some(4_000.0));
        let mut lp = TickLoop::new(&cfg, clock, RtShared::new()).unwrap();
        lp.run(&mut task);
        let c = task.counts();
        // Two stalls: ~1.9 ms (tick 11 starts late) and ~7.9 ms (tick 101).
        assert_eq!(c.ge_period, 2, "{c:?}");
        assert_eq!(c.ge_1ms, 2);
        assert_eq!(c.ge_tcu_limit, 1);
        assert_eq!(task.inner.1, 400, "every tick reached the inner task");
    }

    #[test]
    fn the_spin_floor_counts_whole_periods_in_its_gaps() {
        // 20 ms of spinning on the real clock, no privileges: checks the bookkeeping only.
        let f = spin_on_clock(0.02, 100.0);
        assert_eq!(f.periods, 200);
        assert!(f.lost_periods >= f.gaps_ge_interval);
        assert!(f.gaps_ge_interval >= f.gaps_ge_1ms && f.gaps_ge_1ms >= f.gaps_ge_10ms);
        assert!((f.miss_rate - f.lost_periods as f64 / 200.0).abs() < 1e-12);
    }
}
