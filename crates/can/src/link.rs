//! The rx, tx and log threads between a [`Bus`] and the simulation thread.
//!
//! The simulation side ([`SimPort`]) only ever calls `try_recv`/`try_send` on bounded
//! crossbeam queues: it never blocks and never allocates; a full queue is counted. The
//! rx thread owns reconnection: when the interface is lost it reports it, retries, and the
//! outage goes into the [`LinkReport`] with its duration.

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TryRecvError, TrySendError};
use serde::Serialize;

use dct_signals::{Codec, Frame};

use crate::bus::{Bus, RxFrame, TimestampSource};
use crate::candump::CandumpWriter;
use crate::clock::{unix_ns, Clock};
use crate::error::BusError;
use crate::period::{PeriodReport, PeriodStats};

mod config;
mod late;
mod latency;
pub use config::{LinkConfig, TxWait};
use late::LateWatch;
pub use late::{Due, LateSend, MAX_LATE_SENDS};
pub use latency::{FrameLatency, LatencyRecorder};

/// Counters of the link (all threads), readable at any time.
#[derive(Debug, Default)]
struct Counters {
    rx_frames: AtomicU64,
    tx_queued: AtomicU64,
    tx_frames: AtomicU64,
    rx_queue_overflow: AtomicU64,
    tx_queue_overflow: AtomicU64,
    log_overflow: AtomicU64,
    log_errors: AtomicU64,
    tx_dropped_link_down: AtomicU64,
    tx_kernel_queue_full: AtomicU64,
    tx_errors: AtomicU64,
    rx_errors: AtomicU64,
    rx_unknown_id: AtomicU64,
    outages: AtomicU64,
    tx_empty_looks: AtomicU64,
}

/// A snapshot of the link's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct LinkCounts {
    pub rx_frames: u64,
    /// Frames the sender queued ([`SimPort::try_send`]); those not yet sent, dropped or
    /// refused by the bus are still in the queue.
    pub tx_queued: u64,
    pub tx_frames: u64,
    /// Received frames lost because the simulation thread's queue was full.
    pub rx_queue_overflow: u64,
    /// Frames the simulation thread could not queue for sending.
    pub tx_queue_overflow: u64,
    /// Frames missing from the candump log (queue full).
    pub log_overflow: u64,
    pub log_errors: u64,
    /// Frames not sent because the interface was lost.
    pub tx_dropped_link_down: u64,
    /// Frames the kernel refused with ENOBUFS.
    pub tx_kernel_queue_full: u64,
    pub tx_errors: u64,
    pub rx_errors: u64,
    /// Received frames with identifiers the DBC does not know.
    pub rx_unknown_id: u64,
    /// Times the interface was lost.
    pub outages: u64,
    /// Times the tx thread woke and found its queue empty: its idle wake-ups, the CPU it
    /// costs besides sending ([`TxWait`] decides how many).
    pub tx_empty_looks: u64,
}

impl LinkCounts {
    /// Frames queued and not yet handed to the bus (sent, dropped or refused).
    pub fn tx_in_queue(&self) -> u64 {
        let done =
            self.tx_frames + self.tx_dropped_link_down + self.tx_kernel_queue_full + self.tx_errors;
        self.tx_queued.saturating_sub(done)
    }
}

impl Counters {
    fn snapshot(&self) -> LinkCounts {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        LinkCounts {
            rx_frames: l(&self.rx_frames),
            tx_queued: l(&self.tx_queued),
            tx_frames: l(&self.tx_frames),
            rx_queue_overflow: l(&self.rx_queue_overflow),
            tx_queue_overflow: l(&self.tx_queue_overflow),
            log_overflow: l(&self.log_overflow),
            log_errors: l(&self.log_errors),
            tx_dropped_link_down: l(&self.tx_dropped_link_down),
            tx_kernel_queue_full: l(&self.tx_kernel_queue_full),
            tx_errors: l(&self.tx_errors),
            rx_errors: l(&self.rx_errors),
            rx_unknown_id: l(&self.rx_unknown_id),
            outages: l(&self.outages),
            tx_empty_looks: l(&self.tx_empty_looks),
        }
    }
}

fn inc(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// One loss of the interface.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Outage {
    /// When it was noticed, seconds since the UNIX epoch.
    pub start_s: f64,
    /// How long until the interface was back, s.
    pub duration_s: f64,
}

#[derive(Debug, Default)]
struct Shared {
    up: AtomicBool,
    down_since_ns: AtomicU64,
    counters: Counters,
    outages: Mutex<Vec<Outage>>,
    stop: AtomicBool,
    /// The sender's word that no frame comes before this time, ns on the link's clock;
    /// 0: no word ([`SimPort::announce_next_frames_at`]).
    next_frames_ns: AtomicU64,
}

impl Shared {
    fn mark_down(&self, iface: &str, now_ns: u64, err: &BusError) {
        if self.up.swap(false, Ordering::AcqRel) {
            self.down_since_ns.store(now_ns, Ordering::Release);
            inc(&self.counters.outages);
            tracing::warn!(%iface, "CAN interface lost: {err}; retrying");
        }
    }

    fn mark_up(&self, iface: &str, now_ns: u64) {
        if !self.up.swap(true, Ordering::AcqRel) {
            let since = self.down_since_ns.load(Ordering::Acquire);
            let outage = Outage {
                start_s: since as f64 / 1e9,
                duration_s: now_ns.saturating_sub(since) as f64 / 1e9,
            };
            tracing::warn!(%iface, "CAN interface back after {:.3} s", outage.duration_s);
            self.outages
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(outage);
        }
    }
}

/// A frame in the tx queue, stamped when it was queued (for [`FrameLatency`]), with when it
/// was meant to leave (for [`LateSend`]).
struct Queued {
    frame: Frame,
    queued_ns: u64,
    due: Option<Due>,
}

/// The simulation thread's end of the link. Never blocks.
pub struct SimPort {
    rx: Receiver<RxFrame>,
    tx: Sender<Queued>,
    shared: Arc<Shared>,
    clock: Arc<dyn Clock>,
}

impl SimPort {
    /// The next received frame, if any.
    pub fn try_recv(&self) -> Option<RxFrame> {
        self.rx.try_recv().ok()
    }

    /// Queues a frame for sending; `false` when the queue is full (counted) or the link
    /// has been stopped. Reads the link's clock once, for [`LinkReport::tx_latency`].
    pub fn try_send(&self, frame: Frame) -> bool {
        self.queue(frame, None)
    }

    /// [`SimPort::try_send`] for a frame due at `due`: if it reaches the bus later than
    /// the peer tolerates ([`LinkConfig::peer_timeouts`]), the report says so
    /// ([`LinkReport::late_sends`]).
    pub fn try_send_due(&self, frame: Frame, due: Due) -> bool {
        self.queue(frame, Some(due))
    }

    fn queue(&self, frame: Frame, due: Option<Due>) -> bool {
        let queued_ns = self.clock.now_ns();
        match self.tx.try_send(Queued {
            frame,
            queued_ns,
            due,
        }) {
            Ok(()) => {
                inc(&self.shared.counters.tx_queued);
                true
            }
            Err(TrySendError::Full(_)) => {
                inc(&self.shared.counters.tx_queue_overflow);
                false
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// Whether the interface is currently there.
    pub fn link_up(&self) -> bool {
        self.shared.up.load(Ordering::Acquire)
    }

    /// The link's clock now, ns: the one it stamps frames with (a run's own clock).
    pub fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// Promises that no frame is queued before `wall_ns` (the link's clock), so that a tx
    /// thread that waits with [`TxWait::Announced`] sleeps until then instead of polling.
    /// Call it after queuing the frames of this tick: a frame queued before the announced
    /// time anyway is sent late, within the link's stop-check wait
    /// ([`LinkConfig::recv_poll`]). Costs one atomic store.
    pub fn announce_next_frames_at(&self, wall_ns: u64) {
        // Release: whoever reads this announcement also sees the frames queued before it.
        self.shared.next_frames_ns.store(wall_ns, Ordering::Release);
    }
}

/// What the link did, for the run report.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LinkReport {
    pub iface: String,
    pub fd: bool,
    #[serde(flatten)]
    pub counts: LinkCounts,
    pub outages: Vec<Outage>,
    /// Total time the interface was gone, s (an outage still open at the end included).
    pub down_total_s: f64,
    pub down_at_end: bool,
    /// Actual transmit periods of the periodic messages sent, measured at the socket.
    pub periods: Vec<PeriodReport>,
    /// How long the frames sent waited in the link, from the sender's `try_send` to the
    /// bus; None when none was sent, or without link threads (virtual time: the master
    /// sends itself).
    pub tx_latency: Option<FrameLatency>,
    /// Frames that reached the bus later than the peer tolerates, or never did (sent with
    /// [`SimPort::try_send_due`], judged against [`LinkConfig::peer_timeouts`]), in the
    /// order the link saw them; at most [`MAX_LATE_SENDS`].
    pub late_sends: Vec<LateSend>,
    /// Late frames after the first [`MAX_LATE_SENDS`].
    pub late_sends_not_recorded: u64,
}

/// The running threads; stop them to get the report.
pub struct LinkHandle {
    shared: Arc<Shared>,
    bus: Arc<dyn Bus>,
    clock: Arc<dyn Clock>,
    codec: Arc<Codec>,
    rx: Option<JoinHandle<()>>,
    tx: Option<JoinHandle<TxOutcome>>,
    log: Option<JoinHandle<()>>,
}

impl LinkHandle {
    pub fn counts(&self) -> LinkCounts {
        self.shared.counters.snapshot()
    }

    pub fn link_up(&self) -> bool {
        self.shared.up.load(Ordering::Acquire)
    }

    /// The sender's last word on when its next frames come, ns on the link's clock
    /// ([`SimPort::announce_next_frames_at`]); None before the first.
    pub fn announced_next_frames_ns(&self) -> Option<u64> {
        match self.shared.next_frames_ns.load(Ordering::Acquire) {
            0 => None,
            ns => Some(ns),
        }
    }

    /// Stops the threads, flushes the log and reports.
    pub fn stop(mut self) -> LinkReport {
        self.shared.stop.store(true, Ordering::Release);
        let TxOutcome {
            periods,
            latency,
            late_sends,
            late_sends_not_recorded,
        } = self
            .tx
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        if let Some(t) = self.rx.take() {
            let _ = t.join();
        }
        if let Some(t) = self.log.take() {
            let _ = t.join();
        }
        let now = self.clock.now_ns();
        let outages = self
            .shared
            .outages
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        let down_at_end = !self.shared.up.load(Ordering::Acquire);
        let mut down_total_s: f64 = outages.iter().map(|o| o.duration_s).sum();
        if down_at_end {
            let since = self.shared.down_since_ns.load(Ordering::Acquire);
            down_total_s += now.saturating_sub(since) as f64 / 1e9;
        }
        let periods = self
            .codec
            .messages()
            .zip(periods)
            .filter_map(|(m, p)| {
                let p = p?;
                let nominal = f64::from(m.def().cycle_time_ms?);
                Some(p.report(m.name(), m.def().id, nominal))
            })
            .collect();
        LinkReport {
            iface: self.bus.name().to_string(),
            fd: self.bus.fd_capable(),
            counts: self.shared.counters.snapshot(),
            outages,
            down_total_s,
            down_at_end,
            periods,
            tx_latency: latency,
            late_sends,
            late_sends_not_recorded,
        }
    }
}

impl Drop for LinkHandle {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
    }
}

struct LogEntry {
    timestamp_ns: u64,
    frame: Frame,
}

/// Starts the rx, tx and (with `log`) candump log threads on `bus`. `codec` names the
/// periodic messages whose transmit periods are measured; `clock` stamps sent frames,
/// outages and periods.
pub fn start(
    bus: Arc<dyn Bus>,
    codec: Arc<Codec>,
    clock: Arc<dyn Clock>,
    config: &LinkConfig,
    log: Option<Box<dyn Write + Send>>,
) -> std::io::Result<(SimPort, LinkHandle)> {
    let shared = Arc::new(Shared {
        up: AtomicBool::new(true),
        ..Shared::default()
    });
    let (rx_in, rx_out) = crossbeam_channel::bounded::<RxFrame>(config.rx_queue.max(1));
    let (tx_in, tx_out) = crossbeam_channel::bounded::<Queued>(config.tx_queue.max(1));
    let (log_tx, log_thread) = match log {
        Some(out) => {
            let (log_in, log_out) = crossbeam_channel::bounded::<LogEntry>(config.log_queue.max(1));
            let iface = bus.name().to_string();
            let shared = shared.clone();
            let t = std::thread::Builder::new()
                .name(config.thread_name("log"))
                .spawn(move || log_loop(out, &iface, &log_out, &shared))?;
            (Some(log_in), Some(t))
        }
        None => (None, None),
    };
    let poll = config.recv_poll();
    let retry = config.retry();
    let ends = Ends {
        bus: bus.clone(),
        clock: clock.clone(),
        shared: shared.clone(),
        codec: codec.clone(),
    };
    let rx_thread = {
        let rx = Rx {
            ends: ends.clone(),
            queue: rx_in,
            log: log_tx.clone(),
            pass_unknown: config.pass_unknown_ids,
            poll,
            retry,
        };
        std::thread::Builder::new()
            .name(config.thread_name("rx"))
            .spawn(move || rx.run())?
    };
    let tx_thread = {
        let tx = Tx {
            late: LateWatch::new(&codec, &config.peer_timeouts, config.time_scale),
            ends,
            queue: tx_out,
            log: log_tx,
            wait: Wait::of(config),
        };
        std::thread::Builder::new()
            .name(config.thread_name("tx"))
            .spawn(move || tx.run())?
    };
    let port = SimPort {
        rx: rx_out,
        tx: tx_in,
        shared: shared.clone(),
        clock: clock.clone(),
    };
    let handle = LinkHandle {
        shared,
        bus,
        clock,
        codec,
        rx: Some(rx_thread),
        tx: Some(tx_thread),
        log: log_thread,
    };
    Ok((port, handle))
}

fn to_log(log: Option<&Sender<LogEntry>>, shared: &Shared, timestamp_ns: u64, frame: Frame) {
    if let Some(log) = log {
        if log
            .try_send(LogEntry {
                timestamp_ns,
                frame,
            })
            .is_err()
        {
            inc(&shared.counters.log_overflow);
        }
    }
}

/// What the rx and tx threads both hold: the bus, the clock, the shared state, the DBC.
#[derive(Clone)]
struct Ends {
    bus: Arc<dyn Bus>,
    clock: Arc<dyn Clock>,
    shared: Arc<Shared>,
    codec: Arc<Codec>,
}

struct Rx {
    ends: Ends,
    queue: Sender<RxFrame>,
    log: Option<Sender<LogEntry>>,
    pass_unknown: bool,
    poll: Duration,
    retry: Duration,
}

impl Rx {
    fn run(self) {
        let (bus, shared, clock) = (&*self.ends.bus, &*self.ends.shared, &*self.ends.clock);
        while !shared.stop.load(Ordering::Acquire) {
            if !shared.up.load(Ordering::Acquire) {
                std::thread::sleep(self.retry);
                match bus.reconnect() {
                    Ok(()) => shared.mark_up(bus.name(), clock.now_ns()),
                    Err(e) if e.is_link_lost() => {}
                    Err(e) => tracing::debug!("reconnect: {e}"),
                }
                continue;
            }
            match bus.recv(self.poll) {
                Ok(Some(f)) => {
                    let f = on_link_clock(f, clock, unix_ns(SystemTime::now()));
                    inc(&shared.counters.rx_frames);
                    to_log(self.log.as_ref(), shared, f.timestamp_ns, f.frame);
                    if self
                        .ends
                        .codec
                        .lookup(f.frame.id, f.frame.extended)
                        .is_none()
                    {
                        inc(&shared.counters.rx_unknown_id);
                        if !self.pass_unknown {
                            continue;
                        }
                    }
                    if let Err(TrySendError::Full(_)) = self.queue.try_send(f) {
                        inc(&shared.counters.rx_queue_overflow);
                    }
                }
                Ok(None) => {}
                Err(e) if e.is_link_lost() => shared.mark_down(bus.name(), clock.now_ns(), &e),
                Err(e) => {
                    inc(&shared.counters.rx_errors);
                    tracing::debug!("receive: {e}");
                    // Do not spin on a persistent error.
                    std::thread::sleep(self.poll);
                }
            }
        }
    }
}

/// `f` with its timestamp on the link's clock. A socket stamps frames with the system's
/// realtime clock, which NTP may slew or step during a run, while the link's clock (the
/// run's) advances monotonically from the realtime it read at start: so the frame's age by
/// the realtime clock, `realtime_now_ns` less its stamp, is carried over to the link's
/// clock as it is read. Then its wait until the sim thread applies it is measured on one
/// clock. The virtual bus stamps frames with the link's clock already.
fn on_link_clock(f: RxFrame, clock: &dyn Clock, realtime_now_ns: u64) -> RxFrame {
    match f.source {
        TimestampSource::Virtual => f,
        TimestampSource::Kernel | TimestampSource::User => {
            let age_ns = realtime_now_ns.saturating_sub(f.timestamp_ns);
            RxFrame {
                timestamp_ns: clock.now_ns().saturating_sub(age_ns),
                ..f
            }
        }
    }
}

/// How the tx thread waits on an empty queue.
#[derive(Clone, Copy, Debug)]
enum Wait {
    /// Sleep this long, then look again ([`TxWait::Poll`]).
    Nap(Duration),
    /// Park in `recv_timeout` with this timeout (the stop check; [`TxWait::Block`]).
    Park(Duration),
    /// Sleep until the sender's announced next frame, at most `longest` (the stop check);
    /// without an announcement nap `poll` ([`TxWait::Announced`], [`announced_nap`]).
    Announced { poll: Duration, longest: Duration },
}

impl Wait {
    fn of(config: &LinkConfig) -> Wait {
        match config.tx_wait {
            TxWait::Poll => Wait::Nap(config.tx_poll()),
            TxWait::Block => Wait::Park(config.recv_poll()),
            TxWait::Announced => Wait::Announced {
                poll: config.tx_poll(),
                longest: config.recv_poll(),
            },
        }
    }
}

/// How long a tx thread that waits with [`TxWait::Announced`] sleeps on an empty queue at
/// `now_ns`, when the sender announced its next frame for `next_ns` (0: no announcement).
fn announced_nap(now_ns: u64, next_ns: u64, poll: Duration, longest: Duration) -> Duration {
    if next_ns > now_ns {
        // Nothing comes before then: sleep until it, but see a stop in time.
        return Duration::from_nanos(next_ns - now_ns).min(longest);
    }
    let since = Duration::from_nanos(now_ns - next_ns);
    if next_ns != 0 && since < poll {
        // Due: the sender is building the frames right now; look again shortly.
        poll / 10
    } else {
        // No word, or the sender is late (a stall): poll as `TxWait::Poll` does.
        poll
    }
}

struct Tx {
    ends: Ends,
    queue: Receiver<Queued>,
    log: Option<Sender<LogEntry>>,
    wait: Wait,
    late: LateWatch,
}

impl Tx {
    /// The next frame to send; None when the link stops or the queue's sender is gone.
    fn next_frame(&self) -> Option<Queued> {
        let shared = &*self.ends.shared;
        while !shared.stop.load(Ordering::Acquire) {
            let nap = match self.wait {
                Wait::Nap(nap) => nap,
                Wait::Announced { poll, longest } => {
                    // Read before looking at the queue: an announcement seen here comes
                    // after the frames queued before it, so an empty queue means none is
                    // due before it.
                    let next_ns = shared.next_frames_ns.load(Ordering::Acquire);
                    announced_nap(self.ends.clock.now_ns(), next_ns, poll, longest)
                }
                Wait::Park(timeout) => match self.queue.recv_timeout(timeout) {
                    Ok(f) => return Some(f),
                    Err(RecvTimeoutError::Timeout) => {
                        inc(&shared.counters.tx_empty_looks);
                        continue;
                    }
                    Err(RecvTimeoutError::Disconnected) => return None,
                },
            };
            match self.queue.try_recv() {
                Ok(f) => return Some(f),
                Err(TryRecvError::Empty) => {
                    inc(&shared.counters.tx_empty_looks);
                    std::thread::sleep(nap);
                }
                Err(TryRecvError::Disconnected) => return None,
            }
        }
        None
    }

    fn run(mut self) -> TxOutcome {
        let ends = self.ends.clone();
        let (bus, clock, shared, codec) = (&*ends.bus, &*ends.clock, &*ends.shared, &*ends.codec);
        let mut periods: Vec<Option<PeriodStats>> = codec
            .messages()
            .map(|m| {
                m.def()
                    .cycle_time_ms
                    .map(|c| PeriodStats::new(u64::from(c) * 1_000_000))
            })
            .collect();
        let mut latency = LatencyRecorder::new();
        while let Some(Queued {
            frame,
            queued_ns,
            due,
        }) = self.next_frame()
        {
            let index = codec.lookup(frame.id, frame.extended).map(|m| m.index());
            // A frame not sent is a frame the peer misses: the late watch counts its gap.
            let mut lost = || {
                if let Some(i) = index {
                    self.late.dropped(i, due);
                }
            };
            if !shared.up.load(Ordering::Acquire) {
                inc(&shared.counters.tx_dropped_link_down);
                lost();
                continue;
            }
            match bus.send(&frame) {
                Ok(()) => {
                    let now = clock.now_ns();
                    latency.record(queued_ns, now);
                    inc(&shared.counters.tx_frames);
                    to_log(self.log.as_ref(), shared, now, frame);
                    if let Some(i) = index {
                        self.late.sent(i, due, now);
                        if let Some(Some(p)) = periods.get_mut(i) {
                            p.record(now);
                        }
                    }
                }
                Err(e) if e.is_link_lost() => {
                    inc(&shared.counters.tx_dropped_link_down);
                    shared.mark_down(bus.name(), clock.now_ns(), &e);
                    lost();
                }
                Err(BusError::TxQueueFull { .. }) => {
                    inc(&shared.counters.tx_kernel_queue_full);
                    lost();
                }
                Err(e) => {
                    inc(&shared.counters.tx_errors);
                    tracing::debug!("send: {e}");
                    lost();
                }
            }
        }
        let (late_sends, late_sends_not_recorded) = self.late.finish(codec, clock.now_ns());
        TxOutcome {
            periods,
            latency: latency.report(),
            late_sends,
            late_sends_not_recorded,
        }
    }
}

/// What the tx thread hands back when it ends.
#[derive(Default)]
struct TxOutcome {
    periods: Vec<Option<PeriodStats>>,
    latency: Option<FrameLatency>,
    late_sends: Vec<LateSend>,
    late_sends_not_recorded: u64,
}

fn log_loop(out: Box<dyn Write + Send>, iface: &str, queue: &Receiver<LogEntry>, shared: &Shared) {
    let mut writer = CandumpWriter::new(out);
    // Ends when the rx and tx threads have ended and dropped their senders: every frame
    // they logged is written.
    loop {
        match queue.recv_timeout(Duration::from_millis(100)) {
            Ok(e) => {
                if writer.write(e.timestamp_ns, iface, &e.frame).is_err() {
                    inc(&shared.counters.log_errors);
                }
            }
            Err(RecvTimeoutError::Timeout) => {
                let _ = writer.flush();
            }
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    if writer.flush().is_err() {
        inc(&shared.counters.log_errors);
    }
}

#[cfg(test)]
mod tests {
    use super::{announced_nap, on_link_clock};
    use crate::bus::{RxFrame, TimestampSource};
    use crate::clock::ManualClock;
    use dct_signals::Frame;
    use std::time::Duration;

    #[test]
    fn a_socket_stamp_is_carried_to_the_links_clock_by_its_age() {
        let clock = ManualClock::new(5_000_000);
        let f = |timestamp_ns, source| RxFrame {
            frame: Frame::new(0x100, false, false, &[0; 8]).expect("frame"),
            timestamp_ns,
            source,
        };
        // Stamped 100 us before it was read, by a realtime clock far from the link's.
        let read = on_link_clock(
            f(1_000_500_000, TimestampSource::Kernel),
            &clock,
            1_000_600_000,
        );
        assert_eq!(read.timestamp_ns, 4_900_000);
        assert_eq!(read.source, TimestampSource::Kernel);
        // A stamp ahead of the realtime clock (it stepped back): no age.
        let read = on_link_clock(
            f(2_000_000_000, TimestampSource::User),
            &clock,
            1_000_000_000,
        );
        assert_eq!(read.timestamp_ns, 5_000_000);
        // The virtual bus stamps on the link's clock already.
        let read = on_link_clock(f(123, TimestampSource::Virtual), &clock, 1_000_000_000);
        assert_eq!(read.timestamp_ns, 123);
    }

    #[test]
    fn an_announcing_sender_lets_the_tx_thread_sleep_until_its_next_frame() {
        let poll = Duration::from_micros(100);
        let longest = Duration::from_millis(5);
        let nap =
            |now_us: u64, next_us: u64| announced_nap(now_us * 1000, next_us * 1000, poll, longest);
        // Next frames 1.9 ms ahead: one sleep until then, not 19 polls.
        assert_eq!(nap(10_100, 12_000), Duration::from_micros(1_900));
        // Far ahead (or a clock that stands still): the stop check caps the sleep.
        assert_eq!(nap(10_000, 1_000_000), longest);
        // Due: the sender is building them; a tenth of the poll until they come...
        assert_eq!(nap(12_000, 12_000), Duration::from_micros(10));
        assert_eq!(nap(12_099, 12_000), Duration::from_micros(10));
        // ...then the sender is late (a stall): back to the plain poll.
        assert_eq!(nap(12_100, 12_000), poll);
        // No announcement: the plain poll, even while the clock is near 0.
        assert_eq!(nap(50, 0), poll);
        assert_eq!(nap(10_000, 0), poll);
    }
}
