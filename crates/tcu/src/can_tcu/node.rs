//! A [`CanTcu`] as a running node on a real bus: link threads, a paced control loop on the
//! (scaled) clock it is given ([`run_node_on`]; [`run_node`]: the wall clock), and a report
//! at the end. The `dct-tcu` binary is this on SocketCAN;
//! tests and the bench's built-in TCU run it in a thread on a [`dct_can::VirtualBus`] node.
//!
//! # Time scale
//! The TCU's time is the wall clock divided by `time_scale`: with `time_scale = 40` one
//! TCU millisecond lasts 40 wall milliseconds. A bench inside a VM that simulates 40 times
//! slower than real time then meets a TCU whose cycle, frame periods and supervision
//! timeouts are stretched by the same factor, so neither side sees the other as late.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use dct_can::{link, Bus, Clock, LinkConfig, LinkReport, TxWait, WallClock};

use super::{CanTcu, CanTcuSummary};

/// How a node runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeOptions {
    /// Wall seconds per TCU second (≥ 1e-3; 1 = real time).
    pub time_scale: f64,
    /// Stop after this much TCU time, s; `None`: until the stop flag is set.
    pub duration_s: Option<f64>,
    /// The link threads' settings; its `time_scale` is set to the node's.
    pub link: LinkConfig,
}

impl Default for NodeOptions {
    fn default() -> Self {
        Self {
            time_scale: 1.0,
            duration_s: None,
            link: tcu_link(),
        }
    }
}

/// A TCU node's link: the tx thread parks until the TCU's loop sends (the loop steps every
/// millisecond and can afford the wake-up; polling would cost CPU all the time), threads
/// named `tcu-can-*`.
pub fn tcu_link() -> LinkConfig {
    LinkConfig {
        tx_wait: TxWait::Block,
        thread_prefix: "tcu-can".into(),
        ..LinkConfig::default()
    }
}

/// What a node run did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NodeReport {
    pub tcu: CanTcuSummary,
    pub link: LinkReport,
    pub time_scale: f64,
    /// TCU time run, s.
    pub tcu_time_s: f64,
    pub wall_s: f64,
    /// Loop passes that woke after the next step was already due by a whole cycle or more.
    pub late_wakeups: u64,
    /// Frames the link's tx queue refused.
    pub tx_refused: u64,
}

/// Why a node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("time_scale must be a number >= 0.001, got {0}")]
    TimeScale(f64),
    #[error("duration_s must be positive, got {0}")]
    Duration(f64),
    #[error("cannot start the CAN link threads: {0}")]
    Link(#[from] std::io::Error),
}

/// Runs `tcu` on `bus` until `stop` is set or `duration_s` of TCU time has passed, on the
/// wall clock ([`WallClock`]). Every frame in both directions goes to `log` (candump -L)
/// when given.
pub fn run_node(
    bus: Arc<dyn Bus>,
    tcu: CanTcu,
    opts: &NodeOptions,
    log: Option<Box<dyn Write + Send>>,
    stop: &AtomicBool,
) -> Result<NodeReport, NodeError> {
    run_node_on(Arc::new(WallClock::new()), bus, tcu, opts, log, stop)
}

/// [`run_node`] on `clock`: the TCU's time, its waits, the link's frame timestamps and the
/// report's wall time all come from it (a [`dct_can::ManualClock`] runs the node as fast
/// as the CPU allows, every sleep a jump).
pub fn run_node_on(
    clock: Arc<dyn Clock>,
    bus: Arc<dyn Bus>,
    mut tcu: CanTcu,
    opts: &NodeOptions,
    log: Option<Box<dyn Write + Send>>,
    stop: &AtomicBool,
) -> Result<NodeReport, NodeError> {
    let scale = opts.time_scale;
    if !(scale.is_finite() && scale >= 1e-3) {
        return Err(NodeError::TimeScale(scale));
    }
    if let Some(d) = opts.duration_s {
        if !(d.is_finite() && d > 0.0) {
            return Err(NodeError::Duration(d));
        }
    }
    let link_cfg = LinkConfig {
        time_scale: scale,
        ..opts.link.clone()
    };
    let (port, handle) = link::start(bus, tcu.codec().clone(), clock.clone(), &link_cfg, log)?;
    let start_ns = clock.now_ns();
    let elapsed_ns = || clock.now_ns().saturating_sub(start_ns);
    let tcu_now_us = || (elapsed_ns() as f64 * 1e-3 / scale) as u64;
    let end_us = opts.duration_s.map(|d| (d * 1e6) as u64);
    let cycle_us = tcu.cycle_us();
    let (mut late_wakeups, mut tx_refused) = (0u64, 0u64);
    let mut now_us = 0;
    while !stop.load(Ordering::Acquire) {
        now_us = tcu_now_us();
        if end_us.is_some_and(|e| now_us >= e) {
            break;
        }
        while let Some(rx) = port.try_recv() {
            tcu.on_rx(now_us, &rx.frame);
        }
        if tcu.next_step_us().is_some_and(|n| now_us >= n + cycle_us) {
            late_wakeups += 1;
        }
        tcu.tick(now_us, |f| {
            if !port.try_send(f) {
                tx_refused += 1;
            }
        });
        let next_us = tcu.next_step_us().unwrap_or(now_us + cycle_us);
        let wait_us = next_us.saturating_sub(tcu_now_us()) as f64 * scale;
        // Sleep at least a little so a stopped clock cannot make this a busy loop.
        clock.sleep_until_ns(clock.now_ns() + (wait_us.clamp(50.0, 100_000.0) * 1e3) as u64);
    }
    let link = handle.stop();
    Ok(NodeReport {
        tcu: tcu.summary(),
        link,
        time_scale: scale,
        tcu_time_s: now_us as f64 * 1e-6,
        wall_s: elapsed_ns() as f64 * 1e-9,
        late_wakeups,
        tx_refused,
    })
}
