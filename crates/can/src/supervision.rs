//! Receive supervision of the peer's messages: timeouts, E2E counter and CRC, and the
//! "silent or corrupt peer" flags the watchdog reads from another thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use dct_signals::{Codec, CounterCheck, CounterStatus, DecodeError, Frame, MessageHandle};

/// Supervision settings (part of the scenario config; unknown fields rejected).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionConfig {
    /// A message is missing after this many of its cycle times without a valid frame.
    pub timeout_cycles: f64,
    /// Extra time granted before each message's first frame, ms (the peer boots).
    pub startup_grace_ms: f64,
    /// Consecutive bad frames (CRC, length, repeated counter) of one message that make
    /// the peer "corrupt".
    pub corrupt_after: u32,
}

impl Default for SupervisionConfig {
    fn default() -> Self {
        Self {
            timeout_cycles: 3.0,
            startup_grace_ms: 500.0,
            corrupt_after: 3,
        }
    }
}

/// A message's receive timeout, µs: `timeout_cycles` (at least one) of its cycle time.
pub fn message_timeout_us(cycle_time_ms: u32, config: &SupervisionConfig) -> u64 {
    (f64::from(cycle_time_ms) * 1000.0 * config.timeout_cycles.max(1.0)) as u64
}

/// The shortest receive timeout among the cyclic messages `peer` transmits, as a supervisor
/// with `config` sees them, µs: the longest the bench (or the TCU) may fall silent before its
/// peer declares it lost. None when `peer` sends no cyclic message.
pub fn shortest_timeout_us(codec: &Codec, peer: &str, config: &SupervisionConfig) -> Option<u64> {
    codec
        .messages()
        .filter(|m| m.def().transmitter.as_deref() == Some(peer))
        .filter_map(|m| m.def().cycle_time_ms)
        .map(|ms| message_timeout_us(ms, config))
        .min()
}

/// One of `peer`'s cyclic messages as its supervisor times it out.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PeerTimeout {
    /// The DBC's name of the message, e.g. `BENCH_ClutchFb`.
    pub message: String,
    pub cycle_us: u64,
    pub timeout_us: u64,
}

impl PeerTimeout {
    /// How late (µs) a frame of this message may be before the supervisor may time it out:
    /// the frame before it left on time, so the gap the supervisor sees is one cycle plus
    /// the lateness, and it times out when that gap reaches the timeout.
    pub fn tolerated_lag_us(&self) -> u64 {
        self.timeout_us.saturating_sub(self.cycle_us)
    }
}

/// Every cyclic message `peer` transmits with its timeout under `config`, the least
/// tolerant (smallest [`PeerTimeout::tolerated_lag_us`]) first.
pub fn peer_timeouts(codec: &Codec, peer: &str, config: &SupervisionConfig) -> Vec<PeerTimeout> {
    let mut v: Vec<PeerTimeout> = codec
        .messages()
        .filter(|m| m.def().transmitter.as_deref() == Some(peer))
        .filter_map(|m| {
            let ms = m.def().cycle_time_ms?;
            Some(PeerTimeout {
                message: m.name().to_string(),
                cycle_us: u64::from(ms) * 1000,
                timeout_us: message_timeout_us(ms, config),
            })
        })
        .collect();
    v.sort_by_key(|t| (t.tolerated_lag_us(), t.timeout_us));
    v
}

/// The least tolerant of `timeouts` (smallest [`PeerTimeout::tolerated_lag_us`]): the one
/// that decides how long the sender may stall. None when the peer supervises nothing.
pub fn least_tolerant(timeouts: &[PeerTimeout]) -> Option<&PeerTimeout> {
    timeouts
        .iter()
        .min_by_key(|t| (t.tolerated_lag_us(), t.timeout_us))
}

/// Counts for one supervised message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MessageCounts {
    /// Valid frames (CRC right, length right).
    pub received: u64,
    /// Transitions into timeout.
    pub timeouts: u64,
    pub crc_errors: u64,
    pub wrong_length: u64,
    pub counter_repeated: u64,
    /// Counter jumps (events), and the frames they imply lost.
    pub counter_skipped: u64,
    pub frames_lost: u64,
    /// The longest time between two valid frames, µs (0 before the second frame).
    pub max_gap_us: u64,
}

impl MessageCounts {
    /// End-to-end protection errors: CRC, wrong length, repeated or skipped alive counter.
    /// Timeouts are not E2E errors.
    pub fn e2e_errors(&self) -> u64 {
        self.crc_errors + self.wrong_length + self.counter_repeated + self.counter_skipped
    }
}

/// Summary of one message, for the run report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MessageSupervision {
    pub message: String,
    pub id: u32,
    pub cycle_ms: Option<f64>,
    pub timeout_ms: Option<f64>,
    /// The longest gap between two valid frames, ms (0 before the second frame).
    pub max_gap_ms: f64,
    #[serde(flatten)]
    pub counts: MessageCounts,
    pub in_timeout: bool,
}

/// What the run summary shows of receive supervision.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SupervisionSummary {
    pub peer: String,
    pub messages: Vec<MessageSupervision>,
    /// Frames with identifiers the DBC does not know.
    pub unknown_id: u64,
    /// Valid frames of known messages the peer is not supposed to send.
    pub foreign: u64,
    pub silent_events: u64,
    pub corrupt_events: u64,
    pub silent_now: bool,
    pub corrupt_now: bool,
}

impl SupervisionSummary {
    /// E2E errors over every supervised message ([`MessageCounts::e2e_errors`]).
    pub fn e2e_errors(&self) -> u64 {
        self.messages.iter().map(|m| m.counts.e2e_errors()).sum()
    }

    /// The message whose longest gap between two valid frames overran its cycle most: that
    /// gap, ms, and the message; `None` before any message had two frames.
    pub fn max_gap(&self) -> Option<(f64, &str)> {
        let overrun_ms = |m: &MessageSupervision| m.max_gap_ms - m.cycle_ms.unwrap_or(0.0);
        self.messages
            .iter()
            .filter(|m| m.counts.max_gap_us > 0)
            .max_by(|a, b| overrun_ms(a).total_cmp(&overrun_ms(b)))
            .map(|m| (m.max_gap_ms, m.message.as_str()))
    }
}

/// Flags the watchdog thread reads: lock-free, updated by the supervisor.
#[derive(Debug, Default)]
pub struct PeerHealth {
    silent: AtomicBool,
    corrupt: AtomicBool,
    silent_events: AtomicU64,
    corrupt_events: AtomicU64,
}

impl PeerHealth {
    /// A supervised message of the peer is in timeout.
    pub fn is_silent(&self) -> bool {
        self.silent.load(Ordering::Acquire)
    }
    /// A supervised message of the peer failed E2E checks `corrupt_after` times in a row.
    pub fn is_corrupt(&self) -> bool {
        self.corrupt.load(Ordering::Acquire)
    }
    pub fn is_healthy(&self) -> bool {
        !self.is_silent() && !self.is_corrupt()
    }
    /// Times the peer became silent.
    pub fn silent_events(&self) -> u64 {
        self.silent_events.load(Ordering::Relaxed)
    }
    /// Times the peer became corrupt.
    pub fn corrupt_events(&self) -> u64 {
        self.corrupt_events.load(Ordering::Relaxed)
    }

    fn set(flag: &AtomicBool, events: &AtomicU64, value: bool) {
        if flag.swap(value, Ordering::AcqRel) != value && value {
            events.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A frame the supervisor accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Accepted {
    pub msg: MessageHandle,
    /// `Repeated` means stale content: do not apply it.
    pub counter: Option<CounterStatus>,
}

impl Accepted {
    /// Fresh data: not a repetition of the previous frame.
    pub fn is_fresh(&self) -> bool {
        self.counter != Some(CounterStatus::Repeated)
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Entry {
    supervised: bool,
    /// The peer's event-sent message: neither supervised nor foreign.
    event: bool,
    timeout_us: Option<u64>,
    deadline_us: Option<u64>,
    /// When the last valid frame came, µs.
    last_rx_us: Option<u64>,
    in_timeout: bool,
    consecutive_bad: u32,
    counter: CounterCheck,
    counts: MessageCounts,
}

/// Supervises the messages a peer node sends. Plain data owned by the simulation thread:
/// call [`RxSupervisor::on_frame`] per received frame and [`RxSupervisor::poll`] per tick,
/// both with simulated time; neither allocates.
pub struct RxSupervisor {
    codec: Arc<Codec>,
    peer: String,
    config: SupervisionConfig,
    entries: Vec<Entry>,
    unknown_id: u64,
    foreign: u64,
    health: Arc<PeerHealth>,
}

impl RxSupervisor {
    /// Supervises every message the DBC says `peer` transmits.
    pub fn new(codec: Arc<Codec>, peer: &str, config: SupervisionConfig) -> Self {
        let entries = codec
            .messages()
            .map(|m| {
                let d = m.def();
                let from_peer = d.transmitter.as_deref() == Some(peer);
                // Event-sent messages (no cycle time: the virtual-time step frames) have no
                // timeout to supervise; their protocol checks them.
                let supervised = from_peer && d.cycle_time_ms.is_some();
                let timeout_us = d.cycle_time_ms.map(|ms| message_timeout_us(ms, &config));
                Entry {
                    supervised,
                    event: from_peer && !supervised,
                    timeout_us,
                    ..Entry::default()
                }
            })
            .collect();
        Self {
            codec,
            peer: peer.to_string(),
            config,
            entries,
            unknown_id: 0,
            foreign: 0,
            health: Arc::new(PeerHealth::default()),
        }
    }

    /// The flags for the watchdog.
    pub fn health(&self) -> Arc<PeerHealth> {
        self.health.clone()
    }

    /// The peer's cyclic messages as this supervisor times them out.
    pub fn peer_timeouts(&self) -> Vec<PeerTimeout> {
        peer_timeouts(&self.codec, &self.peer, &self.config)
    }

    fn grace_us(&self) -> u64 {
        (self.config.startup_grace_ms.max(0.0) * 1000.0) as u64
    }

    /// Decodes and checks one received frame at simulated time `now_us`.
    pub fn on_frame(&mut self, now_us: u64, frame: &Frame) -> Result<Accepted, DecodeError> {
        let result = self.codec.decode(frame);
        let msg = match &result {
            Ok(rx) => rx.msg,
            Err(e) => match e.message() {
                Some(m) => m,
                None => {
                    self.unknown_id += 1;
                    return Err(*e);
                }
            },
        };
        let grace = self.grace_us();
        let Some(entry) = self.entries.get_mut(msg.index()) else {
            return result.map(|rx| Accepted {
                msg: rx.msg,
                counter: None,
            });
        };
        if !entry.supervised {
            if result.is_ok() && !entry.event {
                self.foreign += 1;
            }
            return result.map(|rx| Accepted {
                msg: rx.msg,
                counter: None,
            });
        }
        let outcome = match result {
            Ok(rx) => {
                entry.counts.received += 1;
                if let Some(last) = entry.last_rx_us {
                    let gap = now_us.saturating_sub(last);
                    entry.counts.max_gap_us = entry.counts.max_gap_us.max(gap);
                }
                entry.last_rx_us = Some(now_us);
                if let Some(t) = entry.timeout_us {
                    entry.deadline_us = Some(now_us + t);
                }
                let status = rx.counter.map(|c| entry.counter.check(c));
                let bad = match status {
                    Some(CounterStatus::Repeated) => {
                        entry.counts.counter_repeated += 1;
                        true
                    }
                    Some(CounterStatus::Skipped { lost }) => {
                        entry.counts.counter_skipped += 1;
                        entry.counts.frames_lost += u64::from(lost);
                        false
                    }
                    _ => false,
                };
                entry.consecutive_bad = if bad { entry.consecutive_bad + 1 } else { 0 };
                entry.in_timeout = false;
                Ok(Accepted {
                    msg,
                    counter: status,
                })
            }
            Err(e) => {
                match e {
                    DecodeError::BadCrc { .. } => entry.counts.crc_errors += 1,
                    DecodeError::WrongLength { .. } => entry.counts.wrong_length += 1,
                    DecodeError::UnknownId { .. } => {}
                }
                entry.consecutive_bad += 1;
                if entry.deadline_us.is_none() {
                    // A bad first frame still starts the clock, with the boot grace.
                    entry.deadline_us = entry.timeout_us.map(|t| now_us + t + grace);
                }
                Err(e)
            }
        };
        self.update_flags();
        outcome
    }

    /// Checks timeouts at simulated time `now_us`; call once per tick.
    pub fn poll(&mut self, now_us: u64) {
        let grace = self.grace_us();
        let mut changed = false;
        for e in self.entries.iter_mut().filter(|e| e.supervised) {
            let Some(t) = e.timeout_us else { continue };
            // Before the first frame the deadline counts from the first poll.
            let deadline = *e.deadline_us.get_or_insert(now_us + t + grace);
            if now_us >= deadline && !e.in_timeout {
                e.in_timeout = true;
                e.counts.timeouts += 1;
                // After a gap the counter may continue anywhere: start afresh.
                e.counter.reset();
                changed = true;
            }
        }
        if changed {
            self.update_flags();
        }
    }

    fn update_flags(&self) {
        let corrupt_after = self.config.corrupt_after.max(1);
        let silent = self.entries.iter().any(|e| e.supervised && e.in_timeout);
        let corrupt = self
            .entries
            .iter()
            .any(|e| e.supervised && e.consecutive_bad >= corrupt_after);
        let h = &self.health;
        PeerHealth::set(&h.silent, &h.silent_events, silent);
        PeerHealth::set(&h.corrupt, &h.corrupt_events, corrupt);
    }

    /// Counts of one message.
    pub fn counts(&self, msg: MessageHandle) -> Option<MessageCounts> {
        self.entries.get(msg.index()).map(|e| e.counts)
    }

    /// Frames with unknown identifiers seen.
    pub fn unknown_id(&self) -> u64 {
        self.unknown_id
    }

    /// The run summary (allocates: call at the end, or from a non-real-time context).
    pub fn summary(&self) -> SupervisionSummary {
        let messages = self
            .codec
            .messages()
            .zip(&self.entries)
            .filter(|(_, e)| e.supervised)
            .map(|(m, e)| MessageSupervision {
                message: m.name().to_string(),
                id: m.def().id,
                cycle_ms: m.def().cycle_time_ms.map(f64::from),
                timeout_ms: e.timeout_us.map(|t| t as f64 / 1000.0),
                max_gap_ms: e.counts.max_gap_us as f64 / 1000.0,
                counts: e.counts,
                in_timeout: e.in_timeout,
            })
            .collect();
        SupervisionSummary {
            peer: self.peer.clone(),
            messages,
            unknown_id: self.unknown_id,
            foreign: self.foreign,
            silent_events: self.health.silent_events(),
            corrupt_events: self.health.corrupt_events(),
            silent_now: self.health.is_silent(),
            corrupt_now: self.health.is_corrupt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shortest_timeout_is_the_fastest_message_times_the_cycles() {
        let codec = Codec::embedded().expect("the embedded DBC");
        let cfg = SupervisionConfig::default();
        // BENCH_ClutchFb every 2 ms, 3 cycles: what the TCU waits before the bench is lost.
        assert_eq!(shortest_timeout_us(&codec, "BENCH", &cfg), Some(6_000));
        // TCU_ClutchCmd every 2 ms too.
        assert_eq!(shortest_timeout_us(&codec, "TCU", &cfg), Some(6_000));
        let slack = SupervisionConfig {
            timeout_cycles: 10.0,
            ..cfg.clone()
        };
        assert_eq!(shortest_timeout_us(&codec, "BENCH", &slack), Some(20_000));
        assert_eq!(shortest_timeout_us(&codec, "NOBODY", &cfg), None);
        // Less than one cycle is never a timeout.
        let tight = SupervisionConfig {
            timeout_cycles: 0.2,
            ..cfg
        };
        assert_eq!(message_timeout_us(2, &tight), 2_000);
    }

    #[test]
    fn peer_timeouts_put_the_least_tolerant_message_first() {
        let codec = Codec::embedded().expect("the embedded DBC");
        let t = peer_timeouts(&codec, "BENCH", &SupervisionConfig::default());
        assert_eq!(t[0].message, "BENCH_ClutchFb");
        assert_eq!((t[0].cycle_us, t[0].timeout_us), (2_000, 6_000));
        // A frame 4 ms late leaves a 6 ms gap after an on-time one.
        assert_eq!(t[0].tolerated_lag_us(), 4_000);
        assert!(t
            .windows(2)
            .all(|w| w[0].tolerated_lag_us() <= w[1].tolerated_lag_us()));
        assert!(t.iter().all(|m| m.message.starts_with("BENCH_")));
        let shortest = shortest_timeout_us(&codec, "BENCH", &SupervisionConfig::default());
        assert_eq!(t.iter().map(|m| m.timeout_us).min(), shortest);
    }

    #[test]
    fn the_longest_gap_between_valid_frames_is_kept() {
        let codec = Arc::new(Codec::embedded().expect("the embedded DBC"));
        let mut tx = crate::Transmitter::new(codec.clone(), "BENCH", &Default::default())
            .expect("no faults");
        let mut sup = RxSupervisor::new(codec.clone(), "BENCH", SupervisionConfig::default());
        // Every 100 µs, but nothing from 4.1 ms to 11.5 ms: the 2 ms frame sent at 4 ms is
        // followed by one at 11.5 ms (7.5 ms, 5.5 over its cycle), the 5 ms frame sent at 0
        // ms too (11.5 ms, 6.5 over: the worst), the 10 ms frames by 1.5 ms only.
        let ticks = (0..=40).chain(115..=200).map(|k| k * 100u64);
        for now_us in ticks {
            let mut sent = Vec::new();
            tx.tick(now_us, |_, _| {}, |f| sent.push(f));
            for f in sent {
                sup.on_frame(now_us, &f).expect("a valid frame");
            }
        }
        let s = sup.summary();
        let (gap_ms, message) = s.max_gap().expect("frames came");
        assert_eq!(message, "BENCH_TransSpeeds");
        assert!((gap_ms - 11.5).abs() < 1e-9, "{gap_ms}");
        let gap_of = |name: &str| s.messages.iter().find(|m| m.message == name);
        assert_eq!(gap_of("BENCH_ClutchFb").map(|m| m.max_gap_ms), Some(7.5));
        assert_eq!(gap_of("BENCH_SyncFb").map(|m| m.max_gap_ms), Some(11.5));
    }
}
