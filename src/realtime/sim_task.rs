//! The sim thread's task on the executive: per tick it drains the rx queue into the plant's
//! inputs, steps the plant, queues the bench frames due, pushes the frames it applied and one
//! tick record into the bounded queue to the writer (never waiting: a full queue is counted),
//! and tells the watchdog whether the TCU has gone silent.

use crate::bench_side::BenchSide;
use crate::frames::{BenchState, BenchStatus};
use crate::plant_core::PlantCore;
use crate::realtime::late_receipts::LateReceipts;
use crate::realtime::stall_watch::{StallLog, StallWatch};
use crate::tick_record::TickRecord;
use crossbeam_channel::{Sender, TrySendError};
use dct_can::{FrameLatency, LatencyRecorder, PeerHealth, SimPort};
use dct_rt::{Quantity, RtShared, TickContext, TickOutcome, TickTask};
use dct_signals::Frame;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;

/// After the loop has caught up from a lag of at least [`CATCH_UP_LAG_US`], simulated µs
/// before a silent TCU is reported to the watchdog: while the bench catches up its simulated
/// time runs ahead of the TCU's clock, so the TCU's messages time out without the TCU being
/// at fault. 100 ms is past the longest TCU message timeout (`TCU_Status`, 3 x 20 ms), so
/// every message has had time to arrive again.
pub const SILENT_GRACE_AFTER_CATCH_UP_US: u64 = 100_000;
/// A lag (simulated µs) from which a catch-up can make the TCU look silent: a quarter of the
/// shortest TCU message timeout (`TCU_ClutchCmd`, 3 x 2 ms). Smaller misses cannot.
pub const CATCH_UP_LAG_US: f64 = 1500.0;

/// Holds a silent TCU back from the watchdog for [`SILENT_GRACE_AFTER_CATCH_UP_US`] after
/// each tick that started [`CATCH_UP_LAG_US`] or more late (see there why).
#[derive(Debug, Default, Clone, Copy)]
pub struct SilentAfterCatchUp {
    /// Simulated µs of the last such tick.
    last_catch_up_us: Option<u64>,
}

impl SilentAfterCatchUp {
    /// The flag to publish for the tick at simulated `now_us` that started `lag_us`
    /// (simulated µs) late, when the bus supervision says `peer_silent`.
    pub fn update(&mut self, now_us: u64, lag_us: f64, peer_silent: bool) -> bool {
        if lag_us >= CATCH_UP_LAG_US {
            self.last_catch_up_us = Some(now_us);
        }
        let settled = self
            .last_catch_up_us
            .is_none_or(|t| now_us.saturating_sub(t) >= SILENT_GRACE_AFTER_CATCH_UP_US);
        peer_silent && settled
    }
}

/// One thing the sim thread tells the writer.
// The tick variant is large, but boxing it would allocate on the sim thread every tick.
#[allow(clippy::large_enum_variant)]
pub enum Record {
    /// A TCU frame applied at `tick`.
    Frame {
        tick: u64,
        frame: Frame,
    },
    /// The safe state entered at `tick`.
    SafeState {
        tick: u64,
    },
    Tick(TickRecord),
}

/// What the status line shows besides the loop's own figures.
#[derive(Debug, Default)]
pub struct LiveBench {
    pub gear: AtomicU8,
    pub safe_state: AtomicBool,
}

/// What the task hands back after the loop.
pub struct TaskEnd<B: BenchSide> {
    pub core: PlantCore<B>,
    /// Records lost on the full queue to the writer.
    pub records_dropped: u64,
    /// Frames the tx queue refused.
    pub tx_refused: u64,
    /// The bench faults: ticks late past what the TCU's timeouts tolerate.
    pub stalls: StallLog,
    /// The TCU's frames, from their arrival to the tick that applied them.
    pub rx_latency: Option<FrameLatency>,
    /// The plant's step in each tick, wall us on the link's clock; None before any tick.
    pub plant_step_us: Option<dct_rt::Summary>,
}

/// The sim thread's task.
pub struct SimTask<B: BenchSide> {
    core: PlantCore<B>,
    port: SimPort,
    records: Option<Sender<Record>>,
    records_dropped: u64,
    tx_refused: u64,
    ticks: u64,
    shared: Arc<RtShared>,
    health: Arc<PeerHealth>,
    live: Arc<LiveBench>,
    silent_hold: SilentAfterCatchUp,
    /// Wall ns per simulated ns.
    time_scale: f64,
    /// Set in the last tick: the built-in TCU stops before it could see the bench go quiet.
    peer_stop: Option<Arc<AtomicBool>>,
    /// The bench's own lag against the TCU's timeouts: its bench faults.
    stall: StallWatch,
    /// Simulated s per tick (the loop's).
    tick_s: f64,
    /// The wall time last announced to the link for the next bench frames, ns.
    announced_ns: u64,
    /// From each TCU frame's arrival (its bus timestamp) to the start of the tick that
    /// applied it.
    rx_latency: LatencyRecorder,
    /// The TCU frames applied later than the bench's supervision tolerates.
    late_receipts: LateReceipts,
    /// How long the plant's step took in each tick: the model's share of `exec_us`.
    plant_step: Quantity,
}

impl<B: BenchSide> SimTask<B> {
    pub fn new(
        core: PlantCore<B>,
        port: SimPort,
        records: Sender<Record>,
        ticks: u64,
        shared: Arc<RtShared>,
        live: Arc<LiveBench>,
        stall: StallWatch,
    ) -> Self {
        let health = core.bench().health();
        let supervised = core.bench().supervised();
        SimTask {
            core,
            port,
            records: Some(records),
            records_dropped: 0,
            tx_refused: 0,
            ticks,
            shared,
            health,
            live,
            silent_hold: SilentAfterCatchUp::default(),
            time_scale: 1.0,
            peer_stop: None,
            stall,
            tick_s: 0.0,
            announced_ns: 0,
            rx_latency: LatencyRecorder::new(),
            late_receipts: LateReceipts::new(&supervised, 1.0),
            plant_step: Quantity::new(),
        }
    }

    /// The run's time scale (wall / simulated), to judge its lags in simulated time.
    pub fn with_time_scale(mut self, time_scale: f64) -> Self {
        self.time_scale = time_scale;
        self.late_receipts.set_time_scale(time_scale);
        self
    }

    /// A flag to set when the run ends (stops the built-in TCU in step with the bench).
    pub fn with_peer_stop(mut self, stop: Arc<AtomicBool>) -> Self {
        self.peer_stop = Some(stop);
        self
    }

    fn push(&mut self, r: Record) {
        if let Some(q) = &self.records {
            match q.try_send(r) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.records_dropped += 1
                }
            }
        }
    }

    /// Tells the link's tx thread when, in wall time, the next bench frames come: the
    /// release of the tick they are due in, so it sleeps until then instead of polling.
    fn announce_next_frames(&mut self, ctx: &TickContext) {
        let Some(due_us) = self.core.next_frames_due_us() else {
            return;
        };
        let now_us = ctx.sim_time_ns / 1000;
        let ahead_ns = due_us.saturating_sub(now_us) as f64 * 1e3 * self.time_scale;
        let at_ns = ctx.release_ns.saturating_add(ahead_ns as u64);
        if at_ns != self.announced_ns {
            self.announced_ns = at_ns;
            self.port.announce_next_frames_at(at_ns);
        }
    }

    /// Closes the record queue (the writer then finishes) and gives back the parts.
    pub fn finish(mut self) -> TaskEnd<B> {
        self.records = None;
        let stalls = self.stall.finish(self.tick_s);
        let (late_receipts, not_recorded) =
            self.late_receipts.finish(self.tick_s, &stalls.episodes);
        TaskEnd {
            core: self.core,
            records_dropped: self.records_dropped,
            tx_refused: self.tx_refused,
            stalls: stalls.with_late_receipts(late_receipts, not_recorded),
            rx_latency: self.rx_latency.report(),
            plant_step_us: (self.plant_step.count() > 0).then(|| self.plant_step.summary()),
        }
    }
}

impl<B: BenchSide> TickTask for SimTask<B> {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        let k = ctx.tick;
        while let Some(rx) = self.port.try_recv() {
            self.rx_latency.record(rx.timestamp_ns, ctx.wake_ns);
            self.late_receipts
                .on_frame(k, &rx.frame, rx.timestamp_ns, ctx.wake_ns);
            self.core.apply(k, &rx.frame);
            self.push(Record::Frame {
                tick: k,
                frame: rx.frame,
            });
        }
        if ctx.safe_state && !self.core.safe_state() {
            self.core.enter_safe_state();
            self.live.safe_state.store(true, Ordering::Relaxed);
            self.push(Record::SafeState { tick: k });
        }
        let step_start_ns = self.port.now_ns();
        let step = self.core.step(k);
        self.plant_step
            .record(self.port.now_ns().saturating_sub(step_start_ns));
        let state = BenchStatus {
            sim_time_s: ctx.sim_time_s(),
            deadline_misses: self.shared.status().deadline_misses,
            state: if ctx.safe_state {
                BenchState::SafeState
            } else {
                BenchState::Running
            },
        };
        let port = &self.port;
        let mut refused = 0;
        // Due at this tick's release: the link reports a frame the TCU got too late.
        let due = dct_can::Due {
            sim_us: ctx.sim_time_ns / 1000,
            wall_ns: ctx.release_ns,
        };
        self.core.transmit(k, &step.driver, &state, &mut |f| {
            if !port.try_send_due(f, due) {
                refused += 1;
            }
        });
        self.tx_refused += refused;
        self.announce_next_frames(ctx);
        let record = self.core.record(k, &step);
        let tcu = record.tcu;
        self.push(Record::Tick(record));
        let now_us = ctx.sim_time_ns / 1000;
        let lag_us = ctx.lag_ns as f64 / self.time_scale / 1e3;
        self.stall.observe(k, lag_us);
        self.tick_s = ctx.dt_s;
        let silent = self
            .silent_hold
            .update(now_us, lag_us, self.health.is_silent());
        self.shared.set_tcu_silent(silent);
        self.live.gear.store(tcu.current_gear, Ordering::Relaxed);
        let last = k + 1 >= self.ticks;
        if last || self.shared.stop_requested() {
            if let Some(stop) = &self.peer_stop {
                stop.store(true, Ordering::Release);
            }
        }
        if last {
            TickOutcome::Finish
        } else {
            TickOutcome::Continue
        }
    }

    fn enter_safe_state(&mut self) {
        // Takes effect in the tick that follows (`ctx.safe_state`), where it is journaled.
    }

    fn queue_overflows(&self) -> u64 {
        self.records_dropped + self.tx_refused
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silent_tcu_is_held_back_for_the_grace_after_a_catch_up_only() {
        let mut hold = SilentAfterCatchUp::default();
        // No catch-up yet: a silent TCU is reported at once, a talking one never.
        assert!(hold.update(1_000, 0.0, true));
        assert!(!hold.update(1_100, 0.0, false));
        // A lag just under the threshold changes nothing.
        assert!(hold.update(1_200, CATCH_UP_LAG_US - 1.0, true));
        // A tick 2 ms late at t = 10 ms: the TCU looks silent only because the bench ran
        // ahead of it; held back until the grace has passed...
        let t0 = 10_000;
        assert!(!hold.update(t0, 2_000.0, true));
        assert!(!hold.update(t0 + SILENT_GRACE_AFTER_CATCH_UP_US - 100, 0.0, true));
        // ...then reported again.
        assert!(hold.update(t0 + SILENT_GRACE_AFTER_CATCH_UP_US, 0.0, true));
        // Each new catch-up restarts the grace.
        let t1 = t0 + 2 * SILENT_GRACE_AFTER_CATCH_UP_US;
        assert!(!hold.update(t1, CATCH_UP_LAG_US, true));
        assert!(!hold.update(t1 + SILENT_GRACE_AFTER_CATCH_UP_US / 2, 0.0, true));
        assert!(hold.update(t1 + SILENT_GRACE_AFTER_CATCH_UP_US, 0.0, true));
    }
}
