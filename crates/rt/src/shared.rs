//! State shared between the sim thread, the watchdog and the rest of the program, all
//! atomics: the sim thread publishes with plain stores and never waits on anyone.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::RtError;

/// The loop's lifecycle as the watchdog sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopState {
    NotStarted,
    Running,
    /// The loop has stopped ticking; the run's helper threads stay up until `Finished`, so
    /// the sim thread can still read their CPU times (a thread that has ended has no
    /// `/proc` entry to read).
    Ended,
    Finished,
}

/// The watchdog conditions (also the code stored in the abort slot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    DeadlineMiss,
    ConsecutiveMisses,
    HeartbeatStall,
    SilentTcu,
}

impl Condition {
    fn code(self) -> u8 {
        match self {
            Condition::DeadlineMiss => 1,
            Condition::ConsecutiveMisses => 2,
            Condition::HeartbeatStall => 3,
            Condition::SilentTcu => 4,
        }
    }
    fn from_code(c: u8) -> Option<Self> {
        match c {
            1 => Some(Condition::DeadlineMiss),
            2 => Some(Condition::ConsecutiveMisses),
            3 => Some(Condition::HeartbeatStall),
            4 => Some(Condition::SilentTcu),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Condition::DeadlineMiss => "deadline_miss",
            Condition::ConsecutiveMisses => "consecutive_misses",
            Condition::HeartbeatStall => "heartbeat_stall",
            Condition::SilentTcu => "silent_tcu",
        }
    }
}

/// A snapshot for a live status line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LiveStatus {
    /// Ticks completed.
    pub ticks: u64,
    pub deadline_misses: u64,
    pub current_miss_run: u64,
    pub max_miss_run: u64,
    pub last_wake_latency_us: f64,
    pub last_exec_us: f64,
    pub max_lag_us: f64,
    /// The loop is catching up (started its last tick without waiting).
    pub behind: bool,
    pub safe_state: bool,
}

/// Everything the threads share. Create one per run, hand `Arc` clones around.
#[derive(Debug)]
pub struct RtShared {
    // Written by the sim thread only.
    state: AtomicU8,
    heartbeat: AtomicU64,
    deadline_misses: AtomicU64,
    current_miss_run: AtomicU64,
    max_miss_run: AtomicU64,
    /// Runs of consecutive misses that reached the configured threshold.
    long_miss_runs: AtomicU64,
    last_wake_latency_ns: AtomicU64,
    last_exec_ns: AtomicU64,
    max_lag_ns: AtomicU64,
    /// Wall ns at which the tick with the largest lag started (stall attribution).
    max_lag_wake_ns: AtomicU64,
    behind: AtomicBool,
    start_ns: AtomicU64,
    safe_state_entered: AtomicBool,
    // Written by others, read by the sim thread each tick.
    stop: Arc<AtomicBool>,
    abort: AtomicU8,
    safe_state_requested: AtomicBool,
    tcu_silent: AtomicBool,
}

impl Default for RtShared {
    fn default() -> Self {
        RtShared {
            state: AtomicU8::new(0),
            heartbeat: AtomicU64::new(0),
            deadline_misses: AtomicU64::new(0),
            current_miss_run: AtomicU64::new(0),
            max_miss_run: AtomicU64::new(0),
            long_miss_runs: AtomicU64::new(0),
            last_wake_latency_ns: AtomicU64::new(0),
            last_exec_ns: AtomicU64::new(0),
            max_lag_ns: AtomicU64::new(0),
            max_lag_wake_ns: AtomicU64::new(0),
            behind: AtomicBool::new(false),
            start_ns: AtomicU64::new(0),
            safe_state_entered: AtomicBool::new(false),
            stop: Arc::new(AtomicBool::new(false)),
            abort: AtomicU8::new(0),
            safe_state_requested: AtomicBool::new(false),
            tcu_silent: AtomicBool::new(false),
        }
    }
}

/// What the sim thread publishes after every tick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TickPublish {
    pub ticks_done: u64,
    pub deadline_misses: u64,
    pub current_miss_run: u64,
    pub max_miss_run: u64,
    pub long_miss_runs: u64,
    pub wake_latency_ns: u64,
    pub exec_ns: u64,
    pub max_lag_ns: u64,
    pub max_lag_wake_ns: u64,
    pub behind: bool,
}

impl RtShared {
    pub fn new() -> Arc<Self> {
        Arc::new(RtShared::default())
    }

    // ---- for the program (Ctrl-C, bus layer, status line) ----

    /// Ask the loop to stop after the tick in progress (Ctrl-C, SIGTERM, end of scenario).
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The stop flag itself, e.g. for a signal handler.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.stop)
    }

    /// Make SIGINT and SIGTERM set the stop flag. The handler only stores the flag
    /// (async-signal-safe); the loop sees it on its next tick and ends cleanly.
    pub fn install_signal_handlers(&self) -> Result<(), RtError> {
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(sig, self.stop_flag()).map_err(RtError::Signal)?;
        }
        Ok(())
    }

    /// The bus layer says whether the TCU has gone silent (no frames within its timeout).
    pub fn set_tcu_silent(&self, silent: bool) {
        self.tcu_silent.store(silent, Ordering::Relaxed);
    }

    pub fn tcu_silent(&self) -> bool {
        self.tcu_silent.load(Ordering::Relaxed)
    }

    pub fn loop_state(&self) -> LoopState {
        match self.state.load(Ordering::Acquire) {
            0 => LoopState::NotStarted,
            1 => LoopState::Running,
            2 => LoopState::Ended,
            _ => LoopState::Finished,
        }
    }

    /// Ticks completed so far: the heartbeat.
    pub fn heartbeat(&self) -> u64 {
        self.heartbeat.load(Ordering::Acquire)
    }

    pub fn status(&self) -> LiveStatus {
        LiveStatus {
            ticks: self.heartbeat(),
            deadline_misses: self.deadline_misses.load(Ordering::Relaxed),
            current_miss_run: self.current_miss_run.load(Ordering::Relaxed),
            max_miss_run: self.max_miss_run.load(Ordering::Relaxed),
            last_wake_latency_us: self.last_wake_latency_ns.load(Ordering::Relaxed) as f64 / 1e3,
            last_exec_us: self.last_exec_ns.load(Ordering::Relaxed) as f64 / 1e3,
            max_lag_us: self.max_lag_ns.load(Ordering::Relaxed) as f64 / 1e3,
            behind: self.behind.load(Ordering::Relaxed),
            safe_state: self.safe_state_entered.load(Ordering::Relaxed),
        }
    }

    // ---- for the watchdog ----

    pub(crate) fn long_miss_runs(&self) -> u64 {
        self.long_miss_runs.load(Ordering::Relaxed)
    }

    pub(crate) fn deadline_misses(&self) -> u64 {
        self.deadline_misses.load(Ordering::Relaxed)
    }

    /// The loop's largest lag so far and the wall ns its tick started, both ns.
    pub(crate) fn max_lag_and_wake_ns(&self) -> (u64, u64) {
        // The wake time is stored first: a reader that sees the lag sees a wake time at
        // least as recent.
        let lag = self.max_lag_ns.load(Ordering::Acquire);
        (lag, self.max_lag_wake_ns.load(Ordering::Acquire))
    }

    pub(crate) fn start_ns(&self) -> u64 {
        self.start_ns.load(Ordering::Relaxed)
    }

    pub(crate) fn request_safe_state(&self) {
        self.safe_state_requested.store(true, Ordering::SeqCst);
    }

    pub(crate) fn request_abort(&self, why: Condition) {
        // The first abort reason wins.
        let _ = self
            .abort
            .compare_exchange(0, why.code(), Ordering::SeqCst, Ordering::SeqCst);
    }

    // ---- for the sim thread ----

    pub(crate) fn abort_requested(&self) -> Option<Condition> {
        Condition::from_code(self.abort.load(Ordering::Relaxed))
    }

    pub(crate) fn safe_state_requested(&self) -> bool {
        self.safe_state_requested.load(Ordering::Relaxed)
    }

    pub(crate) fn mark_safe_state_entered(&self) {
        self.safe_state_entered.store(true, Ordering::Relaxed);
    }

    pub(crate) fn mark_running(&self, start_ns: u64) {
        self.start_ns.store(start_ns, Ordering::Relaxed);
        self.state.store(1, Ordering::Release);
    }

    pub(crate) fn mark_ended(&self) {
        // Never back from Finished: a guard may have finished the run already.
        let _ = self
            .state
            .compare_exchange(1, 2, Ordering::AcqRel, Ordering::Acquire);
    }

    pub(crate) fn mark_finished(&self) {
        self.state.store(3, Ordering::Release);
    }

    pub(crate) fn publish(&self, p: &TickPublish) {
        self.deadline_misses
            .store(p.deadline_misses, Ordering::Relaxed);
        self.current_miss_run
            .store(p.current_miss_run, Ordering::Relaxed);
        self.max_miss_run.store(p.max_miss_run, Ordering::Relaxed);
        self.long_miss_runs
            .store(p.long_miss_runs, Ordering::Relaxed);
        self.last_wake_latency_ns
            .store(p.wake_latency_ns, Ordering::Relaxed);
        self.last_exec_ns.store(p.exec_ns, Ordering::Relaxed);
        self.max_lag_wake_ns
            .store(p.max_lag_wake_ns, Ordering::Release);
        self.max_lag_ns.store(p.max_lag_ns, Ordering::Release);
        self.behind.store(p.behind, Ordering::Relaxed);
        // Last, with Release: whoever sees this heartbeat sees the counters above.
        self.heartbeat.store(p.ticks_done, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_abort_reason_wins_and_stop_flag_is_shared() {
        let s = RtShared::new();
        assert_eq!(s.abort_requested(), None);
        s.request_abort(Condition::SilentTcu);
        s.request_abort(Condition::HeartbeatStall);
        assert_eq!(s.abort_requested(), Some(Condition::SilentTcu));
        let flag = s.stop_flag();
        assert!(!s.stop_requested());
        flag.store(true, Ordering::SeqCst);
        assert!(s.stop_requested());
    }

    #[test]
    fn sigterm_sets_the_stop_flag() {
        let s = RtShared::new();
        s.install_signal_handlers().unwrap();
        // raise(): to this very thread, handled before it returns (a kill() of the process
        // could be handled by another thread after the assertion). The handler installed
        // above only stores an atomic flag, so the process keeps running.
        signal_hook::low_level::raise(signal_hook::consts::SIGTERM).unwrap();
        assert!(s.stop_requested());
    }
}
