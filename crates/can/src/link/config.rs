//! The link's settings: queue sizes, waits, thread names.

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::supervision::PeerTimeout;

/// Queue sizes and timings of the link threads (scenario config; unknown fields rejected).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Frames waiting for the simulation thread.
    pub rx_queue: usize,
    /// Frames waiting for the tx thread.
    pub tx_queue: usize,
    /// Frames waiting for the log writer.
    pub log_queue: usize,
    /// Longest wait of the rx thread in one receive call, and of a parked tx thread
    /// ([`TxWait::Block`]), ms of wall time at time scale 1: how quickly they see a stop.
    /// Frames wake them at once, so it is no latency; a slowed run (`time_scale` > 1)
    /// stretches it, up to [`RECV_POLL_MAX_MS`] (see [`LinkConfig::recv_poll`]).
    pub recv_poll_ms: f64,
    /// Interval between reconnection attempts while the interface is lost, ms.
    pub retry_ms: f64,
    /// Pass frames with identifiers the DBC does not know to the simulation thread.
    /// Off by default: the rx thread counts and logs them but keeps them off the
    /// simulation thread's queue, so a flood of foreign traffic costs it nothing.
    pub pass_unknown_ids: bool,
    /// How the tx thread waits for frames to send.
    pub tx_wait: TxWait,
    /// The tx thread's nap between looks at an empty queue with [`TxWait::Poll`], µs of
    /// simulated time (stretched by `time_scale`): the most a frame waits before it is sent.
    pub tx_poll_us: f64,
    /// Wall seconds per simulated second of the run (`--time-scale`): the tx poll lasts
    /// `tx_poll_us` × this of wall time, so a slowed run polls as much less often.
    pub time_scale: f64,
    /// The threads are named `<prefix>-rx`, `<prefix>-tx`, `<prefix>-log` (15 bytes at most
    /// in all: the kernel's limit), so a run's per-thread CPU report tells the links apart.
    pub thread_prefix: String,
    /// The peer's supervision of the frames this link sends (e.g. from
    /// [`peer_timeouts`](crate::peer_timeouts)): a frame queued with
    /// [`SimPort::try_send_due`](crate::SimPort::try_send_due) that reaches the bus its
    /// message's [`tolerated_lag_us`](crate::PeerTimeout::tolerated_lag_us) (× `time_scale`)
    /// or more after it was due, or never does, is reported in
    /// [`LinkReport::late_sends`](crate::LinkReport::late_sends). Empty: nothing is judged.
    /// Not read from config files: the bench sets it from the TCU's supervision.
    #[serde(skip)]
    pub peer_timeouts: Vec<PeerTimeout>,
}

/// How the link's tx thread waits for the next frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TxWait {
    /// Naps `tx_poll_us` (× time scale) between looks at an empty queue and never parks:
    /// a parked receiver makes the sender's `try_send` a futex wake-up (10-15 µs in a VM),
    /// which a 10 kHz sim thread cannot afford on nearly every tick.
    Poll,
    /// Sleeps until the time the sender announced for its next frames
    /// ([`SimPort::announce_next_frames_at`](crate::SimPort::announce_next_frames_at)), at
    /// most the stop-check wait ([`LinkConfig::recv_poll`]); then looks every tenth of
    /// `tx_poll_us` until they come, for one `tx_poll_us`, and after that (the sender is
    /// late) every `tx_poll_us`. Never parks, as [`TxWait::Poll`]; without announcements it
    /// is [`TxWait::Poll`]. For a sender whose frames follow a known schedule (the bench's
    /// periodic frames, every 2 ms at the fastest): about one wake-up per due time
    /// instead of one per poll.
    Announced,
    /// Parks in the queue's `recv` until a frame arrives (or the stop check every
    /// `recv_poll_ms`): no CPU while idle, no added delay; the sender pays the wake-up. For a
    /// sender with time to spare (a TCU stepping every millisecond).
    Block,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            rx_queue: 4096,
            tx_queue: 1024,
            log_queue: 65536,
            recv_poll_ms: 5.0,
            retry_ms: 100.0,
            pass_unknown_ids: false,
            tx_wait: TxWait::Poll,
            tx_poll_us: 100.0,
            time_scale: 1.0,
            thread_prefix: "can".into(),
            peer_timeouts: Vec::new(),
        }
    }
}

/// The longest stop-check wait a time scale stretches `recv_poll_ms` to, ms: a stop is
/// still seen within a tenth of a second.
pub const RECV_POLL_MAX_MS: f64 = 100.0;

/// A wait of `v` ms, within 0.1 ms .. 60 s.
fn ms(v: f64) -> Duration {
    Duration::from_secs_f64((v.max(0.1) / 1000.0).min(60.0))
}

/// `time_scale` when it is a positive number, else 1.
fn positive_scale(time_scale: f64) -> f64 {
    if time_scale.is_finite() && time_scale > 0.0 {
        time_scale
    } else {
        1.0
    }
}

impl LinkConfig {
    /// The rx thread's receive timeout and a parked tx thread's stop check, wall time:
    /// `recv_poll_ms` × `time_scale` (never shorter than at scale 1), at most
    /// [`RECV_POLL_MAX_MS`] unless `recv_poll_ms` itself is longer. Each wake-up for the stop
    /// check is a system call; at scale 50 in the TCG VM the 200 a second of each thread
    /// made the TCU's parked tx thread its costliest.
    pub fn recv_poll(&self) -> Duration {
        let base = if self.recv_poll_ms.is_finite() {
            self.recv_poll_ms.max(0.1)
        } else {
            5.0
        };
        ms((base * positive_scale(self.time_scale).max(1.0)).min(RECV_POLL_MAX_MS.max(base)))
    }

    /// The wait between reconnection attempts while the interface is lost: `retry_ms`.
    pub fn retry(&self) -> Duration {
        ms(self.retry_ms)
    }

    /// The tx thread's wall nap with [`TxWait::Poll`]: `tx_poll_us` × `time_scale`, within
    /// 10 µs .. 1 s (a scale that is not a positive number counts as 1).
    pub fn tx_poll(&self) -> Duration {
        let scale = positive_scale(self.time_scale);
        let us = if self.tx_poll_us.is_finite() {
            self.tx_poll_us * scale
        } else {
            100.0
        };
        Duration::from_secs_f64((us * 1e-6).clamp(10e-6, 1.0))
    }

    pub(super) fn thread_name(&self, role: &str) -> String {
        let mut name = format!("{}-{role}", self.thread_prefix);
        name.truncate(15);
        name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(recv_poll_ms: f64, time_scale: f64) -> Duration {
        LinkConfig {
            recv_poll_ms,
            time_scale,
            ..LinkConfig::default()
        }
        .recv_poll()
    }

    #[test]
    fn the_stop_check_stretches_with_the_time_scale_up_to_a_tenth_of_a_second() {
        assert_eq!(at(5.0, 1.0), Duration::from_millis(5));
        assert_eq!(at(5.0, 10.0), Duration::from_millis(50));
        assert_eq!(at(5.0, 50.0), Duration::from_millis(100));
        // A faster-than-real-time run checks as often as at scale 1, never more.
        assert_eq!(at(5.0, 0.5), Duration::from_millis(5));
        // A configured wait above the cap is kept as configured.
        assert_eq!(at(250.0, 50.0), Duration::from_millis(250));
        // Nonsense falls back to the defaults instead of spinning or sleeping for ever.
        assert_eq!(at(f64::NAN, 1.0), Duration::from_millis(5));
        assert_eq!(at(5.0, f64::NAN), Duration::from_millis(5));
        assert_eq!(at(0.0, 1.0), Duration::from_micros(100));
    }
}
