//! Why the loop's longest stall happened, where the machine shows it: a sampler beside the
//! loop (on the other CPUs, at normal priority) reads every few ms the sim CPU's steal,
//! IRQ and softirq time from /proc/stat and the sim thread's run-queue wait from its
//! schedstat. When the loop's longest lag grows, the samples around it say what took the
//! CPU: the hypervisor (steal), another task on that CPU (the sim thread was runnable but
//! waited: another RT thread, or RT throttling), or interrupts. The judging is
//! [`attribute`], a pure function over two samples; the thread around it is thin.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::clock::Clock;
use crate::machine::parse::{self, USER_HZ};
use crate::machine::SysRoot;
use crate::shared::{LoopState, RtShared};

/// One look at the counters, wall ns on the loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Sample {
    pub t_ns: u64,
    /// USER_HZ ticks of the sim CPU.
    pub steal: u64,
    pub irq: u64,
    pub softirq: u64,
    /// The sim thread's run-queue wait so far, ns.
    pub sim_wait_ns: u64,
}

/// What the machine shows about a stall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StallCause {
    /// The stall: the loop's lag at the tick that started latest, us.
    pub lag_us: f64,
    /// Wall s from the run's first release to the end of the stall.
    pub at_s: f64,
    /// The sampled window that holds the stall, ms (the deltas below are over it).
    pub window_ms: f64,
    /// Steal time of the sim CPU in the window, ms (/proc/stat resolution: 10 ms).
    pub steal_ms: f64,
    /// IRQ and softirq time of the sim CPU in the window, ms (10 ms resolution).
    pub irq_ms: f64,
    /// Time the sim thread was runnable but another task had its CPU, ms (exact).
    pub sim_wait_ms: f64,
    /// One of `hypervisor`, `rt_throttling`, `other_task`, `interrupts`, `not_visible`.
    pub cause: String,
    /// The reading in words.
    pub detail: String,
}

/// The sampler's findings over a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StallReport {
    /// The CPU sampled (the sim thread's).
    pub cpu: Option<usize>,
    /// Samples taken and their period, ms.
    pub samples: u64,
    pub sample_period_ms: f64,
    /// Over the whole run: steal time of the sim CPU and the sim thread's run-queue wait, ms.
    pub run_steal_ms: f64,
    pub run_sim_wait_ms: f64,
    /// The longest stall (at least one period), when there was one and samples covered it.
    pub longest: Option<StallCause>,
}

/// What the loop's RT throttling looked like when it ran.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrottleContext {
    /// sched_rt_runtime_us and sched_rt_period_us; runtime -1 = off.
    pub runtime_us: Option<i64>,
    pub period_us: Option<i64>,
    /// The share of each period the loop spins.
    pub spin_share: f64,
}

impl ThrottleContext {
    /// The stop a throttled spinning loop gets each RT period, us; None when it cannot be.
    fn stop_us(&self) -> Option<f64> {
        let rt = self.runtime_us?;
        let period = self.period_us.unwrap_or(1_000_000);
        crate::machine::rt_throttling_warning(Some(rt), Some(period), self.spin_share)?;
        Some((period - rt) as f64)
    }
}

/// Reads what the stall of `lag_us` ending at `end_s` between samples `a` and `b` shows.
pub fn attribute(
    a: &Sample,
    b: &Sample,
    lag_us: f64,
    end_s: f64,
    thr: &ThrottleContext,
) -> StallCause {
    let tick_ms = 1e3 / USER_HZ as f64;
    let d = |x: u64, y: u64| y.saturating_sub(x);
    let steal_ms = d(a.steal, b.steal) as f64 * tick_ms;
    let irq_ms = (d(a.irq, b.irq) + d(a.softirq, b.softirq)) as f64 * tick_ms;
    let sim_wait_ms = d(a.sim_wait_ns, b.sim_wait_ns) as f64 / 1e6;
    let lag_ms = lag_us / 1e3;
    // Steal and IRQ time come in 10 ms ticks: one tick in the window is enough to name them
    // for a stall shorter than a tick.
    let covers = |ms: f64| ms >= (0.5 * lag_ms).min(tick_ms);
    let throttle_stop = thr.stop_us();
    let (cause, detail) = if covers(steal_ms) {
        (
            "hypervisor",
            format!("steal time {steal_ms:.0} ms on the sim CPU: the host ran something else on this vCPU"),
        )
    } else if sim_wait_ms >= 0.5 * lag_ms {
        match throttle_stop {
            Some(stop) if lag_us >= 0.5 * stop => (
                "rt_throttling",
                format!(
                    "the sim thread waited {sim_wait_ms:.1} ms runnable: RT throttling stops a loop spinning {:.0} % of its period for {:.0} ms a second",
                    thr.spin_share * 100.0,
                    stop / 1e3
                ),
            ),
            _ => (
                "other_task",
                format!(
                    "the sim thread waited {sim_wait_ms:.1} ms runnable: another task had its CPU (a higher-priority RT thread, a kernel thread), or the host took the vCPU while the thread was ready (steal under 10 ms does not show in /proc/stat)"
                ),
            ),
        }
    } else if covers(irq_ms) {
        (
            "interrupts",
            format!("{irq_ms:.0} ms of IRQ / softirq time on the sim CPU"),
        )
    } else {
        (
            "not_visible",
            format!(
                "no steal, IRQ or run-queue wait in the window: the CPU was taken where the guest cannot see it (hypervisor without steal accounting, SMI) or inside the kernel (steal {steal_ms:.0} ms, irq {irq_ms:.0} ms, wait {sim_wait_ms:.2} ms)"
            ),
        )
    };
    StallCause {
        lag_us,
        at_s: end_s,
        window_ms: b.t_ns.saturating_sub(a.t_ns) as f64 / 1e6,
        steal_ms,
        irq_ms,
        sim_wait_ms,
        cause: cause.into(),
        detail,
    }
}

/// The sampler's state: a ring of recent samples and the stall found so far.
pub struct Sampler {
    ring: VecDeque<Sample>,
    keep: usize,
    first: Option<Sample>,
    last: Option<Sample>,
    samples: u64,
    longest_seen_ns: u64,
    pending: Option<(u64, u64)>,
    report: StallReport,
    thr: ThrottleContext,
    period_ns: u64,
    settle_ns: u64,
    sample_period: Duration,
}

/// How long after a stall's end the counters are read: steal is accounted at the vCPU's
/// next timer tick.
const SETTLE: Duration = Duration::from_millis(15);

impl Sampler {
    /// `sample_period`: between looks; `history`: how far back the ring reaches.
    pub fn new(
        sample_period: Duration,
        history: Duration,
        thr: ThrottleContext,
        wall_period_ns: u64,
    ) -> Self {
        let keep =
            (history.as_nanos() / sample_period.as_nanos().max(1)).clamp(8, 100_000) as usize;
        Sampler {
            ring: VecDeque::with_capacity(keep),
            keep,
            first: None,
            last: None,
            samples: 0,
            longest_seen_ns: 0,
            pending: None,
            report: StallReport {
                sample_period_ms: sample_period.as_secs_f64() * 1e3,
                ..StallReport::default()
            },
            thr,
            period_ns: wall_period_ns.max(1),
            settle_ns: SETTLE.as_nanos() as u64,
            sample_period,
        }
    }

    /// The wall time between two looks.
    pub fn sample_period(&self) -> Duration {
        self.sample_period
    }

    /// Take one sample. `max_lag_ns` / `max_lag_wake_ns`: the loop's longest lag so far and
    /// the wall time the tick that had it started; `start_ns`: the first release.
    pub fn observe(&mut self, s: Sample, max_lag_ns: u64, max_lag_wake_ns: u64, start_ns: u64) {
        self.samples += 1;
        self.first.get_or_insert(s);
        self.last = Some(s);
        if self.ring.len() == self.keep {
            self.ring.pop_front();
        }
        self.ring.push_back(s);
        if max_lag_ns >= self.period_ns && max_lag_ns > self.longest_seen_ns {
            self.longest_seen_ns = max_lag_ns;
            self.pending = Some((max_lag_ns, max_lag_wake_ns));
        }
        if let Some((lag, wake)) = self.pending {
            if s.t_ns >= wake + self.settle_ns {
                self.pending = None;
                let begin = wake.saturating_sub(lag);
                let a = self.ring.iter().rev().find(|x| x.t_ns <= begin);
                let b = self.ring.iter().find(|x| x.t_ns >= wake + self.settle_ns);
                if let (Some(a), Some(b)) = (a, b) {
                    let end_s = wake.saturating_sub(start_ns) as f64 / 1e9;
                    self.report.longest = Some(attribute(a, b, lag as f64 / 1e3, end_s, &self.thr));
                }
            }
        }
    }

    pub fn finish(mut self, cpu: Option<usize>) -> StallReport {
        if let (Some(a), Some(b)) = (self.first, self.last) {
            let tick_ms = 1e3 / USER_HZ as f64;
            self.report.run_steal_ms = b.steal.saturating_sub(a.steal) as f64 * tick_ms;
            self.report.run_sim_wait_ms = b.sim_wait_ns.saturating_sub(a.sim_wait_ns) as f64 / 1e6;
        }
        self.report.samples = self.samples;
        self.report.cpu = cpu;
        self.report
    }
}

/// Reads one sample for `cpu` and thread `tid` of this process under `root`.
pub fn read_sample(root: &SysRoot, cpu: usize, tid: i64, t_ns: u64) -> Sample {
    let times = root
        .read_raw("proc/stat")
        .and_then(|s| parse::cpu_times(&s, Some(cpu)))
        .unwrap_or_default();
    let wait = root
        .read(&format!("proc/self/task/{tid}/schedstat"))
        .and_then(|s| parse::schedstat(&s))
        .map_or(0, |s| s.wait_ns);
    Sample {
        t_ns,
        steal: times.steal,
        irq: times.irq,
        softirq: times.softirq,
        sim_wait_ns: wait,
    }
}

/// Where the sim thread tells the sampler who and where it is.
#[derive(Debug, Default)]
pub struct SimIdentity {
    pub tid: AtomicI64,
    /// The CPU it was pinned to, +1 (0 = not pinned / not yet).
    pub cpu_plus_one: AtomicI64,
}

/// The sampler thread's body: samples until the loop has finished.
pub fn run_sampler<C: Clock>(
    mut sampler: Sampler,
    shared: &RtShared,
    who: &SimIdentity,
    clock: &C,
    root: &SysRoot,
) -> StallReport {
    let period = sampler.sample_period();
    let mut cpu = None;
    loop {
        let state = shared.loop_state();
        if state == LoopState::Running {
            let tid = who.tid.load(Ordering::Acquire);
            let c = who.cpu_plus_one.load(Ordering::Acquire);
            if tid > 0 && c > 0 {
                let c = (c - 1) as usize;
                cpu = Some(c);
                let s = read_sample(root, c, tid, clock.now_ns());
                let (lag, wake) = shared.max_lag_and_wake_ns();
                sampler.observe(s, lag, wake, shared.start_ns());
            }
        }
        if state == LoopState::Finished {
            return sampler.finish(cpu);
        }
        std::thread::sleep(period);
    }
}

/// Handy for the executive: the identity cell shared with the sim thread.
pub fn identity() -> Arc<SimIdentity> {
    Arc::new(SimIdentity::default())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thr(runtime: i64, spin: f64) -> ThrottleContext {
        ThrottleContext {
            runtime_us: Some(runtime),
            period_us: Some(1_000_000),
            spin_share: spin,
        }
    }

    fn s(t_ms: u64, steal: u64, irq: u64, wait_ms: f64) -> Sample {
        Sample {
            t_ns: t_ms * 1_000_000,
            steal,
            irq,
            softirq: 0,
            sim_wait_ns: (wait_ms * 1e6) as u64,
        }
    }

    #[test]
    fn steal_in_the_window_names_the_hypervisor() {
        let c = attribute(
            &s(0, 5, 0, 0.0),
            &s(40, 7, 0, 0.01),
            18_000.0,
            1.0,
            &thr(-1, 1.0),
        );
        assert_eq!(c.cause, "hypervisor", "{c:?}");
        assert_eq!(c.steal_ms, 20.0);
        assert_eq!(c.window_ms, 40.0);
        // One steal tick (10 ms) is enough for a 7.8 ms stall.
        let c = attribute(
            &s(0, 5, 0, 0.0),
            &s(30, 6, 0, 0.0),
            7_800.0,
            1.0,
            &thr(-1, 1.0),
        );
        assert_eq!(c.cause, "hypervisor");
    }

    #[test]
    fn a_runnable_wait_is_another_task_or_throttling() {
        let a = s(0, 0, 0, 1.0);
        let b = s(80, 0, 0, 51.0);
        // Throttling on and the loop spinning: the 50 ms wait is the throttle.
        let c = attribute(&a, &b, 50_500.0, 3.0, &thr(950_000, 1.0));
        assert_eq!(c.cause, "rt_throttling", "{c:?}");
        assert!((c.sim_wait_ms - 50.0).abs() < 1e-9);
        // Throttling off: another task took the CPU.
        assert_eq!(
            attribute(&a, &b, 50_500.0, 3.0, &thr(-1, 1.0)).cause,
            "other_task"
        );
        // Throttling on but the loop sleeps half the period: the throttle cannot be it.
        assert_eq!(
            attribute(&a, &b, 50_500.0, 3.0, &thr(950_000, 0.5)).cause,
            "other_task"
        );
    }

    #[test]
    fn irqs_and_nothing_at_all_are_told_apart() {
        assert_eq!(
            attribute(
                &s(0, 0, 3, 0.0),
                &s(40, 0, 5, 0.0),
                15_000.0,
                1.0,
                &thr(-1, 1.0)
            )
            .cause,
            "interrupts"
        );
        let c = attribute(
            &s(0, 0, 0, 0.0),
            &s(40, 0, 0, 0.0),
            15_000.0,
            1.0,
            &thr(-1, 1.0),
        );
        assert_eq!(c.cause, "not_visible");
        assert!(c.detail.contains("cannot see"), "{}", c.detail);
    }

    #[test]
    fn the_sampler_attributes_the_longest_stall_once_the_counters_settled() {
        let thr = thr(-1, 1.0);
        let mut sp = Sampler::new(
            Duration::from_millis(5),
            Duration::from_secs(1),
            thr,
            100_000,
        );
        let start = 1_000_000;
        // Steal rises by 2 ticks during a 20 ms stall that ends (the late tick wakes) at 100 ms.
        for k in 0..40u64 {
            let t = k * 5;
            let steal = if t >= 100 { 2 } else { 0 };
            let (lag, wake) = if t >= 100 {
                (20_000_000, 100_000_000)
            } else {
                (0, 0)
            };
            sp.observe(s(t, steal, 0, 0.0), lag, wake, start);
            if t == 110 {
                assert!(
                    sp.report.longest.is_none(),
                    "judged before the counters settled"
                );
            }
        }
        let r = sp.finish(Some(1));
        let l = r.longest.expect("attributed");
        assert_eq!(l.cause, "hypervisor");
        assert_eq!(l.lag_us, 20_000.0);
        assert!((l.at_s - 0.099).abs() < 1e-9, "{}", l.at_s);
        assert_eq!(r.run_steal_ms, 20.0);
        assert_eq!(r.samples, 40);
        assert_eq!(r.cpu, Some(1));
    }

    #[test]
    fn lags_under_a_period_are_not_stalls() {
        let mut sp = Sampler::new(
            Duration::from_millis(5),
            Duration::from_secs(1),
            thr(-1, 1.0),
            100_000,
        );
        for k in 0..20u64 {
            sp.observe(s(k * 5, 0, 0, 0.0), 50_000, 10_000_000, 0);
        }
        assert!(sp.finish(None).longest.is_none());
    }
}
