//! The watchdog: reads what the sim thread publishes, fires conditions (deadline misses,
//! consecutive misses, stalled heartbeat, silent TCU) and applies each one's policy.
//! The logic is `Watchdog::check(now)`, a pure step on the shared state, so tests drive
//! it with a hand-moved clock; `run_watchdog` is the thin thread around it.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::clock::Clock;
use crate::config::{Policy, RtConfig, WatchdogConfig};
use crate::shared::{Condition, LoopState, RtShared};

/// At most this many events are kept in the report; the rest are only counted.
pub const EVENTS_KEPT: usize = 1000;

/// One firing with a policy above `count`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyEvent {
    pub condition: Condition,
    pub policy: Policy,
    /// Ticks completed when it fired.
    pub tick: u64,
    /// Wall ms since the first release.
    pub at_ms: f64,
    pub detail: String,
}

/// How often each condition fired, whatever its policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TriggerCounts {
    pub deadline_miss: u64,
    pub consecutive_misses: u64,
    pub heartbeat_stall: u64,
    pub silent_tcu: u64,
}

impl TriggerCounts {
    fn bump(&mut self, c: Condition) {
        match c {
            Condition::DeadlineMiss => self.deadline_miss += 1,
            Condition::ConsecutiveMisses => self.consecutive_misses += 1,
            Condition::HeartbeatStall => self.heartbeat_stall += 1,
            Condition::SilentTcu => self.silent_tcu += 1,
        }
    }
}

/// The report's `policy_actions`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PolicyActions {
    pub triggers: TriggerCounts,
    /// Warn, safe-state and abort firings, in order (the first `EVENTS_KEPT`).
    pub events: Vec<PolicyEvent>,
    pub events_dropped: u64,
    /// The condition that first asked for the safe state.
    pub safe_state_requested_by: Option<Condition>,
    /// The tick in which the task entered it (filled in from the loop).
    pub safe_state_tick: Option<u64>,
    pub aborted_by: Option<Condition>,
}

/// Warn lines per condition at most this often (wall ns): a run that misses thousands of
/// deadlines must not bury its own status line; every firing is still counted and kept.
pub const WARN_LOG_INTERVAL_NS: u64 = 1_000_000_000;

/// Rate limit of the warn log, per condition.
#[derive(Debug, Default)]
struct WarnThrottle {
    last_ns: [Option<u64>; 4],
    suppressed: [u64; 4],
}

impl WarnThrottle {
    fn slot(c: Condition) -> usize {
        match c {
            Condition::DeadlineMiss => 0,
            Condition::ConsecutiveMisses => 1,
            Condition::HeartbeatStall => 2,
            Condition::SilentTcu => 3,
        }
    }

    /// Some(lines suppressed since the last one) when a line may be logged at `now_ns`.
    fn admit(&mut self, c: Condition, now_ns: u64) -> Option<u64> {
        let i = Self::slot(c);
        match self.last_ns[i] {
            Some(t) if now_ns.saturating_sub(t) < WARN_LOG_INTERVAL_NS => {
                self.suppressed[i] += 1;
                None
            }
            _ => {
                self.last_ns[i] = Some(now_ns);
                Some(std::mem::take(&mut self.suppressed[i]))
            }
        }
    }
}

/// The watchdog's state between polls.
pub struct Watchdog {
    cfg: WatchdogConfig,
    stall_ns: u64,
    poll_ns: u64,
    shared: Arc<RtShared>,
    seen_misses: u64,
    seen_long_runs: u64,
    last_heartbeat: u64,
    last_change_ns: Option<u64>,
    stalled: bool,
    tcu_silent: bool,
    actions: PolicyActions,
    warn_log: WarnThrottle,
}

impl Watchdog {
    pub fn new(cfg: &RtConfig, shared: Arc<RtShared>) -> Self {
        Watchdog {
            cfg: cfg.watchdog.clone(),
            // Stall time is simulated; the loop runs `time_scale` slower in wall time.
            stall_ns: (cfg.watchdog.heartbeat_stall.stall_ms * 1e6 * cfg.time_scale) as u64,
            // The poll too: a slowed run's conditions change as much more slowly.
            poll_ns: (cfg.watchdog.poll_interval_ms * 1e6 * cfg.time_scale) as u64,
            shared,
            seen_misses: 0,
            seen_long_runs: 0,
            last_heartbeat: 0,
            last_change_ns: None,
            stalled: false,
            tcu_silent: false,
            actions: PolicyActions::default(),
            warn_log: WarnThrottle::default(),
        }
    }

    /// Wall poll interval, ns: `poll_interval_ms` × the time scale.
    pub fn poll_interval_ns(&self) -> u64 {
        self.poll_ns
    }

    pub fn actions(&self) -> &PolicyActions {
        &self.actions
    }

    pub fn into_actions(self) -> PolicyActions {
        self.actions
    }

    /// Look once at the shared state at wall time `now_ns` (the loop's clock) and apply
    /// the policy of every condition that fired. Returns how many fired.
    pub fn check(&mut self, now_ns: u64) -> usize {
        let state = self.shared.loop_state();
        if state == LoopState::NotStarted {
            return 0;
        }
        let before = self.total_triggers();

        let misses = self.shared.deadline_misses();
        if misses > self.seen_misses {
            let new = misses - self.seen_misses;
            self.seen_misses = misses;
            let c = &self.cfg.deadline_miss;
            if misses >= c.threshold {
                let detail = format!("{new} new deadline miss(es), {misses} in total");
                self.fire(Condition::DeadlineMiss, c.policy, now_ns, detail);
            }
        }

        let runs = self.shared.long_miss_runs();
        if runs > self.seen_long_runs {
            let c = &self.cfg.consecutive_misses;
            let detail = format!(
                "{} run(s) of >= {} consecutive misses (longest so far {})",
                runs - self.seen_long_runs,
                c.threshold,
                self.shared.status().max_miss_run
            );
            self.seen_long_runs = runs;
            self.fire(Condition::ConsecutiveMisses, c.policy, now_ns, detail);
        }

        if state == LoopState::Running {
            self.check_heartbeat(now_ns);
        }

        let silent = self.shared.tcu_silent();
        if silent && !self.tcu_silent {
            let detail = "the bus layer reports no frames from the TCU".to_string();
            self.fire(
                Condition::SilentTcu,
                self.cfg.silent_tcu.policy,
                now_ns,
                detail,
            );
        }
        self.tcu_silent = silent;

        (self.total_triggers() - before) as usize
    }

    fn check_heartbeat(&mut self, now_ns: u64) {
        let hb = self.shared.heartbeat();
        let since = match self.last_change_ns {
            None => {
                // First look at a running loop: start the clock from here.
                self.last_heartbeat = hb;
                self.last_change_ns = Some(now_ns);
                return;
            }
            Some(t) => t,
        };
        if hb != self.last_heartbeat {
            self.last_heartbeat = hb;
            self.last_change_ns = Some(now_ns);
            self.stalled = false;
        } else if !self.stalled && now_ns.saturating_sub(since) > self.stall_ns {
            self.stalled = true;
            let detail = format!(
                "no tick completed for {:.3} ms (limit {:.3} ms wall)",
                now_ns.saturating_sub(since) as f64 / 1e6,
                self.stall_ns as f64 / 1e6
            );
            self.fire(
                Condition::HeartbeatStall,
                self.cfg.heartbeat_stall.policy,
                now_ns,
                detail,
            );
        }
    }

    fn total_triggers(&self) -> u64 {
        let t = &self.actions.triggers;
        t.deadline_miss + t.consecutive_misses + t.heartbeat_stall + t.silent_tcu
    }

    fn fire(&mut self, condition: Condition, policy: Policy, now_ns: u64, detail: String) {
        self.actions.triggers.bump(condition);
        let name = condition.name();
        match policy {
            Policy::Count => return,
            Policy::Warn => match self.warn_log.admit(condition, now_ns) {
                Some(0) => tracing::warn!("watchdog: {name}: {detail}"),
                Some(n) => tracing::warn!(
                    "watchdog: {name}: {detail} ({n} more warning(s) in the last second not logged)"
                ),
                None => {}
            },
            Policy::SafeState => {
                tracing::warn!("watchdog: {name}: {detail}; entering the safe state");
                self.shared.request_safe_state();
                self.actions
                    .safe_state_requested_by
                    .get_or_insert(condition);
            }
            Policy::Abort => {
                tracing::error!("watchdog: {name}: {detail}; aborting the run");
                self.shared.request_abort(condition);
                self.actions.aborted_by.get_or_insert(condition);
            }
        }
        if self.actions.events.len() < EVENTS_KEPT {
            let start = self.shared.start_ns();
            self.actions.events.push(PolicyEvent {
                condition,
                policy,
                tick: self.shared.heartbeat(),
                at_ms: now_ns.saturating_sub(start) as f64 / 1e6,
                detail,
            });
        } else {
            self.actions.events_dropped += 1;
        }
    }
}

/// The watchdog thread's body: poll until the loop has finished, then one last look so
/// that nothing the loop published at its end goes uncounted.
pub fn run_watchdog<C: Clock + ?Sized>(wd: &mut Watchdog, clock: &C) {
    let poll_ns = wd.poll_interval_ns().max(1);
    loop {
        let finished = wd.shared.loop_state() == LoopState::Finished;
        let now = clock.now_ns();
        wd.check(now);
        if finished {
            return;
        }
        clock.sleep_until_ns(now + poll_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;
    use crate::tick_loop::{StopReason, TickContext, TickLoop, TickOutcome, TickTask};

    /// Costs scripted per tick on the manual clock; counts safe-state calls.
    struct Task {
        clock: ManualClock,
        cost: fn(u64) -> u64,
        safe_state_calls: u32,
    }

    impl TickTask for Task {
        fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
            self.clock.advance_ns((self.cost)(ctx.tick));
            TickOutcome::Continue
        }
        fn enter_safe_state(&mut self) {
            self.safe_state_calls += 1;
        }
    }

    struct Rig {
        clock: ManualClock,
        shared: Arc<RtShared>,
        lp: TickLoop<ManualClock>,
        wd: Watchdog,
        task: Task,
    }

    fn rig(cfg: RtConfig, cost: fn(u64) -> u64) -> Rig {
        let clock = ManualClock::new(0);
        let shared = RtShared::new();
        let lp = TickLoop::new(&cfg, clock.clone(), shared.clone()).unwrap();
        let wd = Watchdog::new(&cfg, shared.clone());
        let task = Task {
            clock: clock.clone(),
            cost,
            safe_state_calls: 0,
        };
        Rig {
            clock,
            shared,
            lp,
            wd,
            task,
        }
    }

    impl Rig {
        /// n ticks, a watchdog look after each.
        fn ticks(&mut self, n: u64) -> Option<StopReason> {
            for _ in 0..n {
                if let Some(r) = self.lp.run_tick(&mut self.task) {
                    return Some(r);
                }
                self.wd.check(self.clock.now_ns());
            }
            None
        }
    }

    fn overrun_at_5_and_20(k: u64) -> u64 {
        if k == 5 || k == 20 {
            450_000 // ends 350 us late: 4 misses in a row (5..=8 or 20..=23)
        } else {
            10_000
        }
    }

    #[test]
    fn nothing_fires_before_the_loop_starts_or_on_a_clean_run() {
        let mut r = rig(RtConfig::default(), |_| 10_000);
        assert_eq!(r.wd.check(1_000_000_000), 0);
        assert_eq!(r.ticks(100), None);
        assert_eq!(r.wd.actions(), &PolicyActions::default());
    }

    #[test]
    fn deadline_misses_are_counted_under_the_count_policy_and_nothing_else_happens() {
        let mut r = rig(RtConfig::default(), overrun_at_5_and_20);
        r.ticks(40);
        let a = r.wd.actions();
        // One trigger per look that saw new misses: one per missed tick here.
        assert_eq!(a.triggers.deadline_miss, 8);
        assert!(a
            .events
            .iter()
            .all(|e| e.condition != Condition::DeadlineMiss));
        assert_eq!(r.task.safe_state_calls, 0);
    }

    #[test]
    fn a_miss_threshold_delays_the_policy_and_warn_logs_events() {
        let mut cfg = RtConfig::default();
        cfg.watchdog.deadline_miss.policy = Policy::Warn;
        cfg.watchdog.deadline_miss.threshold = 6;
        let mut r = rig(cfg, overrun_at_5_and_20);
        r.ticks(40);
        let ev: Vec<&PolicyEvent> =
            r.wd.actions()
                .events
                .iter()
                .filter(|e| e.condition == Condition::DeadlineMiss)
                .collect();
        // Misses 6, 7 and 8 (ticks 21..=23) are at or past the threshold.
        assert_eq!(ev.len(), 3);
        assert!(ev.iter().all(|e| e.policy == Policy::Warn));
        assert_eq!(ev[0].tick, 22); // seen after tick 21 completed
        assert!(ev[2].detail.contains("8 in total"), "{}", ev[2].detail);
    }

    #[test]
    fn each_run_of_consecutive_misses_fires_once_and_safe_state_reaches_the_task() {
        let mut cfg = RtConfig::default();
        cfg.watchdog.consecutive_misses.threshold = 3;
        cfg.watchdog.consecutive_misses.policy = Policy::SafeState;
        let mut r = rig(cfg, overrun_at_5_and_20);
        r.ticks(12);
        assert_eq!(r.wd.actions().triggers.consecutive_misses, 1);
        assert_eq!(
            r.wd.actions().safe_state_requested_by,
            Some(Condition::ConsecutiveMisses)
        );
        // The third miss in a row is tick 7; the watchdog sees it after tick 7 and the
        // loop enters the safe state at the start of tick 8.
        assert_eq!(r.task.safe_state_calls, 1);
        r.ticks(30);
        assert_eq!(r.wd.actions().triggers.consecutive_misses, 2);
        assert_eq!(r.task.safe_state_calls, 1, "safe state is entered once");
        assert_eq!(r.lp.finish().safe_state_tick, Some(8));
    }

    #[test]
    fn abort_stops_the_loop_on_its_next_tick() {
        let mut cfg = RtConfig::default();
        cfg.watchdog.consecutive_misses.threshold = 2;
        cfg.watchdog.consecutive_misses.policy = Policy::Abort;
        let mut r = rig(cfg, overrun_at_5_and_20);
        let stop = r.ticks(100);
        assert_eq!(
            stop,
            Some(StopReason::Aborted(Condition::ConsecutiveMisses))
        );
        // Second miss in a row is tick 6; the loop stops before computing tick 7.
        assert_eq!(r.lp.ticks(), 7);
        assert_eq!(
            r.wd.actions().aborted_by,
            Some(Condition::ConsecutiveMisses)
        );
    }

    #[test]
    fn a_stalled_heartbeat_fires_once_per_stall_after_the_configured_time() {
        let mut cfg = RtConfig::default();
        cfg.watchdog.heartbeat_stall.stall_ms = 5.0;
        cfg.watchdog.heartbeat_stall.policy = Policy::Warn;
        let mut r = rig(cfg, |_| 10_000);
        r.ticks(3);
        // The sim thread hangs: time passes, the heartbeat does not move.
        let t = r.clock.now_ns();
        assert_eq!(r.wd.check(t + 4_000_000), 0);
        assert_eq!(
            r.wd.check(t + 5_000_000),
            0,
            "exactly the limit is not a stall"
        );
        assert_eq!(r.wd.check(t + 5_000_001), 1);
        assert_eq!(r.wd.check(t + 50_000_000), 0, "one stall fires once");
        // Ticks resume (late, caught up), the condition re-arms and can fire again.
        r.clock.set_ns(t + 50_000_000);
        r.ticks(1);
        let t2 = r.clock.now_ns();
        r.wd.check(t2);
        assert_eq!(r.wd.check(t2 + 5_000_001), 1);
        let a = r.wd.actions();
        assert_eq!(a.triggers.heartbeat_stall, 2);
        assert_eq!(a.events[0].condition, Condition::HeartbeatStall);
        assert_eq!(a.events[0].tick, 3);
    }

    #[test]
    fn stall_time_is_simulated_time_stretched_by_the_time_scale() {
        let mut cfg = RtConfig {
            time_scale: 10.0,
            ..RtConfig::default()
        };
        cfg.watchdog.heartbeat_stall.stall_ms = 5.0;
        let mut r = rig(cfg, |_| 10_000);
        r.ticks(2);
        let t = r.clock.now_ns();
        assert_eq!(r.wd.check(t + 49_000_000), 0);
        assert_eq!(r.wd.check(t + 50_000_001), 1);
        // The poll is simulated time too: 1 ms default, 10 ms of wall at this scale.
        assert_eq!(r.wd.poll_interval_ns(), 10_000_000);
    }

    #[test]
    fn a_finished_loop_is_not_a_stalled_one() {
        let mut r = rig(RtConfig::default(), |_| 10_000);
        r.ticks(3);
        r.shared.mark_finished();
        assert_eq!(r.wd.check(r.clock.now_ns() + 10_000_000_000), 0);
    }

    #[test]
    fn warn_lines_are_limited_to_one_per_second_per_condition() {
        let mut t = WarnThrottle::default();
        let s = WARN_LOG_INTERVAL_NS;
        assert_eq!(t.admit(Condition::DeadlineMiss, 0), Some(0));
        assert_eq!(t.admit(Condition::DeadlineMiss, s / 2), None);
        assert_eq!(t.admit(Condition::DeadlineMiss, s - 1), None);
        // Another condition has its own budget.
        assert_eq!(t.admit(Condition::SilentTcu, s / 2), Some(0));
        // A second on: logged, with the count of the two held back.
        assert_eq!(t.admit(Condition::DeadlineMiss, s), Some(2));
        assert_eq!(t.admit(Condition::DeadlineMiss, 2 * s), Some(0));
    }

    #[test]
    fn a_silent_tcu_fires_on_each_rising_edge_of_the_flag() {
        let mut cfg = RtConfig::default();
        cfg.watchdog.silent_tcu.policy = Policy::Abort;
        let mut r = rig(cfg, |_| 10_000);
        r.ticks(2);
        r.shared.set_tcu_silent(true);
        assert_eq!(r.wd.check(r.clock.now_ns()), 1);
        assert_eq!(r.wd.check(r.clock.now_ns()), 0);
        assert_eq!(r.ticks(1), Some(StopReason::Aborted(Condition::SilentTcu)));
        r.shared.set_tcu_silent(false);
        r.wd.check(r.clock.now_ns());
        r.shared.set_tcu_silent(true);
        assert_eq!(r.wd.check(r.clock.now_ns()), 1);
        assert_eq!(r.wd.actions().triggers.silent_tcu, 2);
    }

    #[test]
    fn the_watchdog_thread_ends_after_a_last_look_at_a_finished_loop() {
        let mut r = rig(RtConfig::default(), overrun_at_5_and_20);
        r.lp.run_tick(&mut r.task);
        for _ in 0..9 {
            r.lp.run_tick(&mut r.task);
        }
        r.shared.mark_finished();
        run_watchdog(&mut r.wd, &r.clock);
        // The misses of ticks 5..=8 are picked up by the final look.
        assert_eq!(r.wd.actions().triggers.deadline_miss, 1);
    }
}
