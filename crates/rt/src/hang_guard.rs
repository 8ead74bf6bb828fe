//! The last resort when a tick never returns. The watchdog's abort stops the loop at the
//! end of the tick in progress; a tick that hangs (a plant bug, a blocked call) never gets
//! there, and the run would hang with it. The hang guard watches from a thread of its own:
//! once an abort was asked for and no tick has completed for `grace` since, it hands the
//! last published status to its callback (which writes what it can and ends the process).
//! The decision is [`HangGuard::check`], a pure step on the shared state with a time the
//! caller gives, so tests drive it by hand.

use std::sync::Arc;
use std::time::Duration;

use crate::clock::Clock;
use crate::shared::{Condition, LiveStatus, LoopState, RtShared};

/// What the callback gets.
#[derive(Debug, Clone)]
pub struct Hung {
    /// The condition whose abort the loop did not honour.
    pub aborted_by: Condition,
    /// Wall ns from the abort request to the decision.
    pub waited_ns: u64,
    /// The loop's last published status (ticks done, misses, lag).
    pub status: LiveStatus,
}

/// The guard's state between looks.
pub struct HangGuard {
    shared: Arc<RtShared>,
    grace_ns: u64,
    /// (heartbeat, wall ns) when the abort was first seen or the heartbeat last moved.
    since: Option<(u64, u64)>,
}

impl HangGuard {
    pub fn new(shared: Arc<RtShared>, grace: Duration) -> Self {
        HangGuard {
            shared,
            grace_ns: grace.as_nanos().min(u128::from(u64::MAX)) as u64,
            since: None,
        }
    }

    /// Look once at wall time `now_ns`: Some when the loop is hung past the grace.
    pub fn check(&mut self, now_ns: u64) -> Option<Hung> {
        if self.shared.loop_state() != LoopState::Running {
            self.since = None;
            return None;
        }
        let aborted_by = self.shared.abort_requested()?;
        let hb = self.shared.heartbeat();
        match self.since {
            Some((seen, t)) if seen == hb => {
                let waited_ns = now_ns.saturating_sub(t);
                (waited_ns >= self.grace_ns).then(|| Hung {
                    aborted_by,
                    waited_ns,
                    status: self.shared.status(),
                })
            }
            // First look after the abort, or a tick completed since: the loop is alive.
            _ => {
                self.since = Some((hb, now_ns));
                None
            }
        }
    }
}

/// Starts the guard's thread: it looks every `poll`, ends when the loop has finished, and
/// calls `on_hung` once if the loop hangs. Detached on purpose: a hung loop is never
/// joined, so nothing may wait for this thread either.
pub fn spawn<C, F>(
    shared: Arc<RtShared>,
    clock: C,
    grace: Duration,
    poll: Duration,
    on_hung: F,
) -> std::io::Result<()>
where
    C: Clock + 'static,
    F: FnOnce(Hung) + Send + 'static,
{
    let poll_ns = poll.as_nanos().clamp(1, u128::from(u64::MAX)) as u64;
    std::thread::Builder::new()
        .name("dct-hang-guard".into())
        .spawn(move || {
            let mut guard = HangGuard::new(Arc::clone(&shared), grace);
            loop {
                if shared.loop_state() == LoopState::Finished {
                    return;
                }
                let now = clock.now_ns();
                if let Some(h) = guard.check(now) {
                    on_hung(h);
                    return;
                }
                clock.sleep_until_ns(now + poll_ns);
            }
        })
        .map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_loop_that_ignores_an_abort_for_the_grace_is_hung() {
        let shared = RtShared::new();
        let mut g = HangGuard::new(Arc::clone(&shared), Duration::from_millis(500));
        // Not started, then running without an abort: never hung, however long.
        assert!(g.check(0).is_none());
        shared.mark_running(0);
        assert!(g.check(10_000 * MS).is_none());
        // The watchdog aborts; the tick in progress never ends.
        shared.request_abort(Condition::HeartbeatStall);
        assert!(
            g.check(10_000 * MS).is_none(),
            "first look starts the grace"
        );
        assert!(g.check(10_499 * MS).is_none());
        let h = g.check(10_500 * MS).expect("hung after the grace");
        assert_eq!(h.aborted_by, Condition::HeartbeatStall);
        assert_eq!(h.waited_ns, 500 * MS);
    }

    #[test]
    fn a_tick_completing_after_the_abort_restarts_the_grace_and_finishing_clears_it() {
        let shared = RtShared::new();
        let mut g = HangGuard::new(Arc::clone(&shared), Duration::from_millis(500));
        shared.mark_running(0);
        shared.request_abort(Condition::DeadlineMiss);
        assert!(g.check(0).is_none());
        shared.publish(&crate::shared::TickPublish {
            ticks_done: 1,
            deadline_misses: 0,
            current_miss_run: 0,
            max_miss_run: 0,
            long_miss_runs: 0,
            wake_latency_ns: 0,
            exec_ns: 0,
            max_lag_ns: 0,
            max_lag_wake_ns: 0,
            behind: false,
        });
        assert!(
            g.check(400 * MS).is_none(),
            "a tick completed: the loop is alive"
        );
        assert!(
            g.check(800 * MS).is_none(),
            "grace counts from the last tick"
        );
        assert!(g.check(900 * MS).is_some());
        shared.mark_finished();
        assert!(
            g.check(10_000 * MS).is_none(),
            "a finished loop is never hung"
        );
    }
}
