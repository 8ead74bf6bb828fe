//! The link's settings: queue sizes, waits, thread names.

use std::time::Duration;

use serde::{Deserialize, Serialize};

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
    /// Longest wait of the rx thread in one receive call, ms (also how quickly it stops).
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
}

/// How the link's tx thread waits for the next frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TxWait {
    /// Naps `tx_poll_us` (× time scale) between looks at an empty queue and never parks:
    /// a parked receiver makes the sender's `try_send` a futex wake-up (10-15 µs in a VM),
    /// which a 10 kHz sim thread cannot afford on nearly every tick.
    Poll,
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
        }
    }
}

impl LinkConfig {
    /// The tx thread's wall nap with [`TxWait::Poll`]: `tx_poll_us` × `time_scale`, within
    /// 10 µs .. 1 s (a scale that is not a positive number counts as 1).
    pub fn tx_poll(&self) -> Duration {
        let scale = if self.time_scale.is_finite() && self.time_scale > 0.0 {
            self.time_scale
        } else {
            1.0
        };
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
