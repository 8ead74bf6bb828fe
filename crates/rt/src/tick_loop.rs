//! The tick loop: absolute releases, sleep-then-spin waiting, one task step per tick,
//! timing recorded and published. Simulated time is the tick index: a late tick is still
//! computed and the loop catches up; it never skips a tick.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::clock::Clock;
use crate::config::RtConfig;
use crate::error::RtError;
use crate::shared::{Condition, RtShared, TickPublish};
use crate::stats::{TickSample, TimingRecorder};

/// What the task learns about the tick it is computing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickContext {
    /// Tick index from 0; simulated time is `tick * dt_s`, never skipping.
    pub tick: u64,
    /// Simulated time at the start of this tick, ns (`tick * period_ns`).
    pub sim_time_ns: u64,
    /// Simulated step, s (1 / rate_hz): what the plant integrates over.
    pub dt_s: f64,
    /// Wall time the tick was due, ns on the loop's clock.
    pub release_ns: u64,
    /// Wall time it must be finished by (the next release), ns.
    pub deadline_ns: u64,
    /// Wall time it actually started, ns.
    pub wake_ns: u64,
    /// `wake_ns - release_ns`: how late it started, ns.
    pub lag_ns: u64,
    /// The loop is behind and catching up (this tick started without waiting).
    pub behind: bool,
    /// The watchdog put the bench in its safe state; the task must hold it.
    pub safe_state: bool,
}

impl TickContext {
    pub fn sim_time_s(&self) -> f64 {
        self.tick as f64 * self.dt_s
    }
}

/// The task's answer after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickOutcome {
    Continue,
    /// The task is done (end of scenario): stop after this tick.
    Finish,
}

/// The work done every tick: the lead implements it for plant + bus.
///
/// `tick` runs on the sim thread under the loop's rules: no allocation, no lock, no
/// system call, never block on a queue (count the overflow instead).
pub trait TickTask {
    /// Compute one tick: drain inputs, step the plant, push outputs and the tick record.
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome;

    /// Put the bench in its safe state (clutch commands to zero, forks to neutral, engine
    /// torque request released). Called once, on the sim thread, before the tick in
    /// which the watchdog's request is seen; later ticks carry `ctx.safe_state`.
    fn enter_safe_state(&mut self);

    /// Frames or records dropped because a queue was full, over the run so far.
    fn queue_overflows(&self) -> u64 {
        0
    }
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "condition")]
pub enum StopReason {
    /// The task returned `Finish`.
    Completed,
    /// `max_ticks` reached.
    MaxTicks,
    /// The stop flag was set (Ctrl-C, SIGTERM, the program).
    Stopped,
    /// A watchdog condition with the abort policy fired.
    Aborted(Condition),
}

/// What the loop hands back when it is done.
#[derive(Debug)]
pub struct LoopSummary {
    pub stop_reason: StopReason,
    pub ticks: u64,
    /// The tick in which the safe state was entered, if it was.
    pub safe_state_tick: Option<u64>,
    /// Wall time from the first release to the end of the last tick, s.
    pub wall_duration_s: f64,
    pub recorder: TimingRecorder,
}

/// The loop itself. Drive it tick by tick with [`TickLoop::run_tick`] (tests) or to the
/// end with [`TickLoop::run`].
pub struct TickLoop<C: Clock> {
    clock: C,
    shared: Arc<RtShared>,
    rec: TimingRecorder,
    period_ns: u64,
    period_s: f64,
    wall_period_ns: f64,
    margin_ns: u64,
    unpaced: bool,
    max_ticks: Option<u64>,
    start_ns: Option<u64>,
    last_end_ns: u64,
    max_lag_wake_ns: u64,
    next_tick: u64,
    safe_state_tick: Option<u64>,
    stop: Option<StopReason>,
}

impl<C: Clock> TickLoop<C> {
    /// Validates `cfg` and allocates every buffer the run needs.
    pub fn new(cfg: &RtConfig, clock: C, shared: Arc<RtShared>) -> Result<Self, RtError> {
        cfg.validate()?;
        Ok(TickLoop {
            clock,
            shared,
            rec: TimingRecorder::new(
                cfg.histogram_buckets_us,
                cfg.watchdog.consecutive_misses.threshold,
            ),
            period_ns: cfg.period_ns(),
            period_s: cfg.period_s(),
            wall_period_ns: cfg.wall_period_ns(),
            margin_ns: cfg.wall_spin_margin_ns().round() as u64,
            unpaced: cfg.unpaced,
            max_ticks: cfg.max_ticks,
            start_ns: None,
            last_end_ns: 0,
            max_lag_wake_ns: 0,
            next_tick: 0,
            safe_state_tick: None,
            stop: None,
        })
    }

    /// Fix the schedule: tick 0 is released one wall period from now.
    pub fn start(&mut self) {
        if self.start_ns.is_none() {
            let t0 = self.clock.now_ns() + self.wall_period_ns.round() as u64;
            self.start_ns = Some(t0);
            self.last_end_ns = t0;
            self.shared.mark_running(t0);
        }
    }

    /// Absolute release of tick `k`, wall ns. Computed from k, so no drift accumulates.
    pub fn release_ns(&self, k: u64) -> u64 {
        self.start_ns.unwrap_or(0) + (k as f64 * self.wall_period_ns).round() as u64
    }

    fn pending_stop(&self) -> Option<StopReason> {
        if let Some(c) = self.shared.abort_requested() {
            return Some(StopReason::Aborted(c));
        }
        if self.shared.stop_requested() {
            return Some(StopReason::Stopped);
        }
        match self.max_ticks {
            Some(m) if self.next_tick >= m => Some(StopReason::MaxTicks),
            _ => None,
        }
    }

    /// Wait for the next release and compute one tick. Returns why the loop stopped, if
    /// it has (then further calls do nothing and return the same reason).
    pub fn run_tick<T: TickTask + ?Sized>(&mut self, task: &mut T) -> Option<StopReason> {
        if self.stop.is_some() {
            return self.stop;
        }
        self.start();
        if let Some(r) = self.pending_stop() {
            self.stop = Some(r);
            return self.stop;
        }
        let k = self.next_tick;
        let (release, deadline, wake, waited) = if self.unpaced {
            let now = self.clock.now_ns();
            (now, u64::MAX, now, true)
        } else {
            let release = self.release_ns(k);
            let deadline = self.release_ns(k + 1);
            let now = self.clock.now_ns();
            if now < release {
                if release - now > self.margin_ns {
                    self.clock.sleep_until_ns(release - self.margin_ns);
                }
                (release, deadline, self.clock.spin_until_ns(release), true)
            } else {
                (release, deadline, now, false)
            }
        };

        if self.safe_state_tick.is_none() && self.shared.safe_state_requested() {
            task.enter_safe_state();
            self.safe_state_tick = Some(k);
            self.shared.mark_safe_state_entered();
        }
        let ctx = TickContext {
            tick: k,
            sim_time_ns: k * self.period_ns,
            dt_s: self.period_s,
            release_ns: release,
            deadline_ns: deadline,
            wake_ns: wake,
            lag_ns: wake.saturating_sub(release),
            behind: !waited,
            safe_state: self.safe_state_tick.is_some(),
        };
        let outcome = task.tick(&ctx);
        let end = self.clock.now_ns();

        let sample = TickSample {
            tick: k,
            release_ns: release,
            wake_ns: wake,
            end_ns: end,
            deadline_ns: deadline,
            waited,
        };
        self.rec.record(&sample);
        if sample.wake_latency_ns() > 0 && sample.wake_latency_ns() == self.rec.max_lag_ns() {
            self.max_lag_wake_ns = wake;
        }
        self.last_end_ns = end;
        self.next_tick = k + 1;
        self.shared.publish(&TickPublish {
            ticks_done: self.next_tick,
            deadline_misses: self.rec.deadline_misses(),
            current_miss_run: self.rec.current_miss_run(),
            max_miss_run: self.rec.max_miss_run(),
            long_miss_runs: self.rec.long_miss_runs(),
            wake_latency_ns: sample.wake_latency_ns(),
            exec_ns: sample.exec_ns(),
            max_lag_ns: self.rec.max_lag_ns(),
            max_lag_wake_ns: self.max_lag_wake_ns,
            behind: !waited,
        });
        if outcome == TickOutcome::Finish {
            self.stop = Some(StopReason::Completed);
        }
        self.stop
    }

    /// Run until the task finishes, `max_ticks`, the stop flag or a watchdog abort. The
    /// loop is then `Ended`; `finish` makes it `Finished`, which ends the helper threads.
    pub fn run<T: TickTask + ?Sized>(&mut self, task: &mut T) -> StopReason {
        loop {
            if let Some(r) = self.run_tick(task) {
                self.shared.mark_ended();
                return r;
            }
        }
    }

    pub fn recorder(&self) -> &TimingRecorder {
        &self.rec
    }

    pub fn ticks(&self) -> u64 {
        self.next_tick
    }

    /// End the run (if it has not ended) and hand back its figures.
    pub fn finish(self) -> LoopSummary {
        self.shared.mark_finished();
        let start = self.start_ns.unwrap_or(0);
        LoopSummary {
            stop_reason: self.stop.unwrap_or(StopReason::Stopped),
            ticks: self.next_tick,
            safe_state_tick: self.safe_state_tick,
            wall_duration_s: self.last_end_ns.saturating_sub(start) as f64 / 1e9,
            recorder: self.rec,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;

    /// A task whose cost per tick the test scripts, on the manual clock.
    struct Scripted {
        clock: ManualClock,
        cost_ns: Box<dyn Fn(u64) -> u64>,
        seen: Vec<TickContext>,
        safe_state_calls: u32,
        finish_at: Option<u64>,
    }

    impl Scripted {
        fn new(clock: &ManualClock, cost_ns: impl Fn(u64) -> u64 + 'static) -> Self {
            Scripted {
                clock: clock.clone(),
                cost_ns: Box::new(cost_ns),
                seen: Vec::new(),
                safe_state_calls: 0,
                finish_at: None,
            }
        }
    }

    impl TickTask for Scripted {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            self.seen.push(*ctx);
            self.clock.advance_ns((self.cost_ns)(ctx.tick));
            if self.finish_at == Some(ctx.tick) {
                TickOutcome::Finish
            } else {
                TickOutcome::Continue
            }
        }
        fn enter_safe_state(&mut self) {
            self.safe_state_calls += 1;
        }
    }

    fn cfg(max_ticks: u64) -> RtConfig {
        RtConfig {
            max_ticks: Some(max_ticks),
            ..RtConfig::default()
        }
    }

    #[test]
    fn on_time_ticks_start_at_their_release_and_sim_time_is_the_tick_index() {
        let clock = ManualClock::new(1_000_000);
        let shared = RtShared::new();
        let mut l = TickLoop::new(&cfg(5), clock.clone(), shared.clone()).unwrap();
        let mut task = Scripted::new(&clock, |_| 10_000);
        assert_eq!(l.run(&mut task), StopReason::MaxTicks);
        // Ended, not Finished: the helper threads outlive the loop until `finish`.
        assert_eq!(shared.loop_state(), crate::shared::LoopState::Ended);
        assert_eq!(task.seen.len(), 5);
        for (k, c) in task.seen.iter().enumerate() {
            assert_eq!(c.tick, k as u64);
            assert_eq!(c.sim_time_ns, k as u64 * 100_000);
            assert_eq!(c.release_ns, 1_100_000 + k as u64 * 100_000);
            assert_eq!(c.wake_ns, c.release_ns);
            assert_eq!(c.deadline_ns, c.release_ns + 100_000);
            assert!(!c.behind);
        }
        let s = l.finish();
        assert_eq!(s.ticks, 5);
        assert_eq!(s.recorder.deadline_misses(), 0);
        assert_eq!(s.recorder.exec().max, 10.0);
        assert_eq!(shared.heartbeat(), 5);
        assert_eq!(shared.loop_state(), crate::shared::LoopState::Finished);
    }

    #[test]
    fn an_overrun_is_caught_up_without_skipping_a_tick() {
        let clock = ManualClock::new(0);
        let shared = RtShared::new();
        let mut l = TickLoop::new(&cfg(20), clock.clone(), shared.clone()).unwrap();
        // Tick 5 takes 350 us (3.5 periods); all others 20 us.
        let mut task = Scripted::new(&clock, |k| if k == 5 { 350_000 } else { 20_000 });
        l.run(&mut task);
        let ticks: Vec<u64> = task.seen.iter().map(|c| c.tick).collect();
        assert_eq!(ticks, (0..20).collect::<Vec<_>>(), "a tick was skipped");
        // Tick 5 ends 250 us past its deadline; 6..=9 start behind (20 us each, so the
        // lag shrinks by 80 us a tick) and tick 10 can wait again.
        let behind: Vec<u64> = task
            .seen
            .iter()
            .filter(|c| c.behind)
            .map(|c| c.tick)
            .collect();
        assert_eq!(behind, vec![6, 7, 8, 9]);
        let lags: Vec<u64> = task.seen[5..11].iter().map(|c| c.lag_ns).collect();
        assert_eq!(lags, vec![0, 250_000, 170_000, 90_000, 10_000, 0]);
        let r = l.recorder();
        // Tick 8 ends 110 us after its release: still a miss; tick 9 ends at +30 us.
        assert_eq!(r.miss_ticks(), &[5, 6, 7, 8]);
        assert_eq!(r.max_miss_run(), 4);
        assert_eq!(r.max_lag_ns(), 250_000);
        let c = r.catch_up();
        assert_eq!((c.episodes, c.behind_ticks, c.longest_ticks), (1, 4, 4));
        assert!((c.longest_us - 400.0).abs() < 1e-9, "{c:?}");
        let st = shared.status();
        assert_eq!(st.deadline_misses, 4);
        assert_eq!(st.max_miss_run, 4);
        assert!(!st.behind);
    }

    #[test]
    fn time_scale_stretches_the_wall_schedule_but_not_simulated_time() {
        let clock = ManualClock::new(0);
        let c = RtConfig {
            time_scale: 37.0,
            ..cfg(3)
        };
        let mut l = TickLoop::new(&c, clock.clone(), RtShared::new()).unwrap();
        // 3 ms of work is fine in a 3.7 ms wall period, a miss at scale 1.
        let mut task = Scripted::new(&clock, |_| 3_000_000);
        l.run(&mut task);
        assert_eq!(task.seen[2].release_ns - task.seen[1].release_ns, 3_700_000);
        assert_eq!(task.seen[2].sim_time_ns, 200_000);
        assert_eq!(task.seen[2].dt_s, 1e-4);
        assert_eq!(l.recorder().deadline_misses(), 0);
    }

    #[test]
    fn a_late_wake_is_recorded_as_wake_latency() {
        let clock = ManualClock::new(0);
        let c = RtConfig {
            spin_margin_us: Some(0.0), // sleep only: the wake latency is the clock's
            ..cfg(4)
        };
        let mut l = TickLoop::new(&c, clock.clone(), RtShared::new()).unwrap();
        clock.set_wake_latency_ns(80_000);
        let mut task = Scripted::new(&clock, |_| 10_000);
        l.run(&mut task);
        assert!(task.seen.iter().all(|c| c.lag_ns == 80_000 && !c.behind));
        let r = l.recorder();
        assert_eq!(r.deadline_misses(), 0); // 80 + 10 us < 100 us
        assert_eq!(r.wake_latency().max, 80.0);
        assert_eq!(r.turnaround().max, 90.0);
        assert_eq!(r.cyclic_histogram().counts[80], 4);
    }

    #[test]
    fn spinning_hides_sleep_latency_smaller_than_the_margin() {
        let clock = ManualClock::new(0);
        let c = RtConfig {
            spin_margin_us: Some(30.0),
            ..cfg(4)
        };
        let mut l = TickLoop::new(&c, clock.clone(), RtShared::new()).unwrap();
        clock.set_wake_latency_ns(25_000); // wakes 5 us before the release, then spins
        let mut task = Scripted::new(&clock, |_| 10_000);
        l.run(&mut task);
        assert!(task.seen.iter().all(|c| c.lag_ns == 0));
    }

    #[test]
    fn stop_flag_abort_and_finish_end_the_loop_with_their_reason() {
        let clock = ManualClock::new(0);
        let shared = RtShared::new();
        let mut l = TickLoop::new(&cfg(1000), clock.clone(), shared.clone()).unwrap();
        let mut task = Scripted::new(&clock, |_| 1_000);
        for _ in 0..3 {
            assert_eq!(l.run_tick(&mut task), None);
        }
        shared.request_stop();
        assert_eq!(l.run_tick(&mut task), Some(StopReason::Stopped));
        assert_eq!(task.seen.len(), 3);

        let shared = RtShared::new();
        let mut l = TickLoop::new(&cfg(1000), clock.clone(), shared.clone()).unwrap();
        l.run_tick(&mut task);
        shared.request_abort(Condition::HeartbeatStall);
        shared.request_stop(); // abort is reported in preference to the plain stop
        assert_eq!(
            l.run_tick(&mut task),
            Some(StopReason::Aborted(Condition::HeartbeatStall))
        );

        let mut l = TickLoop::new(&cfg(1000), clock.clone(), RtShared::new()).unwrap();
        let mut task = Scripted::new(&clock, |_| 1_000);
        task.finish_at = Some(7);
        assert_eq!(l.run(&mut task), StopReason::Completed);
        assert_eq!(l.finish().ticks, 8);
    }

    #[test]
    fn a_safe_state_request_is_honoured_once_on_the_next_tick() {
        let clock = ManualClock::new(0);
        let shared = RtShared::new();
        let mut l = TickLoop::new(&cfg(10), clock.clone(), shared.clone()).unwrap();
        let mut task = Scripted::new(&clock, |_| 1_000);
        for _ in 0..4 {
            l.run_tick(&mut task);
        }
        shared.request_safe_state();
        l.run(&mut task);
        assert_eq!(task.safe_state_calls, 1);
        assert!(task.seen[..4].iter().all(|c| !c.safe_state));
        assert!(task.seen[4..].iter().all(|c| c.safe_state));
        assert_eq!(l.finish().safe_state_tick, Some(4));
        assert!(shared.status().safe_state);
    }

    #[test]
    fn unpaced_runs_never_wait_and_never_miss() {
        let clock = ManualClock::new(0);
        let c = RtConfig {
            unpaced: true,
            ..cfg(50)
        };
        let mut l = TickLoop::new(&c, clock.clone(), RtShared::new()).unwrap();
        let mut task = Scripted::new(&clock, |_| 500_000); // 5 periods per tick
        l.run(&mut task);
        assert_eq!(task.seen.len(), 50);
        assert_eq!(l.recorder().deadline_misses(), 0);
        assert_eq!(task.seen[49].sim_time_ns, 49 * 100_000);
    }

    #[test]
    fn an_invalid_config_is_refused() {
        let c = RtConfig {
            rate_hz: 0,
            ..RtConfig::default()
        };
        assert!(TickLoop::new(&c, ManualClock::new(0), RtShared::new()).is_err());
    }
}
