//! A [`CanTcu`] stepped by the bench in virtual time ([`dct_sil`]): on every step the frames
//! received are applied at the step's simulated time, the node ticks once at that time, its
//! frames go out and the step is closed. Supervision, the logic's timeouts and the transmit
//! schedule all run on simulated time; the wall clock only times out a bench that is gone.
//!
//! The node ticks once per step, so the step length (the DBC's `SilStepTimeUs`, 1 ms) must
//! not exceed the TCU's cycle (`cycle_us`, 1 ms): a longer step makes the logic step once per
//! step (counted as late steps in the report).

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use dct_can::candump::CandumpWriter;
use dct_can::Bus;
use dct_signals::Frame;
use dct_sil::{SilClient, SilConfig, SilCounts, SilError, StepEvent};

use super::{CanTcu, CanTcuSummary};

/// How a virtual-time run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SilOutcome {
    /// The bench sent its final `BENCH_TimeSync`.
    Final,
    /// The stop flag was set (SIGINT, SIGTERM) between two steps.
    Stopped,
    /// The bench stopped answering or the interface went away.
    BenchGone,
    /// The bench broke the step protocol.
    ProtocolError,
    /// A bus or usage error on the TCU's side.
    Failed,
}

/// What a virtual-time node run did (`tcu.json` in `--clock virtual`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SilNodeReport {
    pub clock: &'static str,
    pub outcome: SilOutcome,
    /// The error that ended the run, with what the TCU last saw.
    pub error: Option<String>,
    pub iface: String,
    pub tcu: CanTcuSummary,
    pub sil: SilCounts,
    /// Simulated time of the last step, s.
    pub tcu_time_s: f64,
    pub wall_s: f64,
    /// Steps after which the logic was still due (the step is longer than the TCU cycle).
    pub late_steps: u64,
}

/// Runs `tcu` stepped by the bench on `bus` until the final step, an error or `stop`.
/// Every frame in both directions goes to `log` (candump -L, stamped with simulated time).
/// Never fails: how it ended is the report's `outcome` and `error`.
pub fn run_sil_node(
    bus: Arc<dyn Bus>,
    mut tcu: CanTcu,
    config: &SilConfig,
    log: Option<Box<dyn Write + Send>>,
    stop: &AtomicBool,
) -> SilNodeReport {
    let wall = Instant::now();
    let iface = bus.name().to_string();
    let mut log = log.map(CandumpWriter::new);
    let mut late_steps = 0;
    let mut client = None;
    let result = SilClient::new(bus, config.clone()).and_then(|c| {
        let sil = client.insert(c);
        let mut out = Vec::new();
        loop {
            if stop.load(Ordering::Acquire) {
                return Ok(SilOutcome::Stopped);
            }
            let step = match sil.wait_step()? {
                StepEvent::Step(step) => step,
                StepEvent::Final { .. } => return Ok(SilOutcome::Final),
            };
            let now_us = step.now_us;
            for f in &step.frames {
                tcu.on_rx(now_us, f);
            }
            out.clear();
            tcu.tick(now_us, |f| out.push(f));
            if tcu.next_step_us().is_some_and(|n| n <= now_us) {
                late_steps += 1;
            }
            for f in &out {
                sil.send(f)?;
            }
            sil.step_done()?;
            if let Some(w) = log.as_mut() {
                log_step(w, &iface, now_us, &step.frames, &out);
            }
        }
    });
    if let Some(w) = log.as_mut() {
        if let Err(e) = w.flush() {
            tracing::warn!("candump log: {e}");
        }
    }
    let (outcome, error) = match result {
        Ok(o) => (o, None),
        Err(e) => (outcome_of(&e), Some(e.to_string())),
    };
    SilNodeReport {
        clock: "virtual",
        outcome,
        error,
        iface,
        tcu: tcu.summary(),
        sil: client.as_ref().map(SilClient::counts).unwrap_or_default(),
        tcu_time_s: client.as_ref().and_then(SilClient::now_us).unwrap_or(0) as f64 * 1e-6,
        wall_s: wall.elapsed().as_secs_f64(),
        late_steps,
    }
}

fn outcome_of(e: &SilError) -> SilOutcome {
    if e.is_bench_gone() {
        SilOutcome::BenchGone
    } else if e.is_protocol() {
        SilOutcome::ProtocolError
    } else {
        SilOutcome::Failed
    }
}

fn log_step<W: Write>(
    w: &mut CandumpWriter<W>,
    iface: &str,
    now_us: u64,
    rx: &[Frame],
    tx: &[Frame],
) {
    let ns = now_us * 1000;
    for f in rx.iter().chain(tx) {
        if let Err(e) = w.write(ns, iface, f) {
            tracing::warn!("candump log: {e}");
            return;
        }
    }
}
