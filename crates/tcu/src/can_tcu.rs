//! The reference TCU behind the DBC frames: the same [`Tcu`] logic as in lockstep runs,
//! fed from the bench's frames and answering with its own.
//!
//! One [`CanTcu`] is plain data driven with TCU time in µs (simulated time in tests, the
//! scaled wall clock in the `dct-tcu` binary, see [`node`]):
//! - [`CanTcu::on_rx`] per received frame: decode, receive supervision (timeouts, alive
//!   counter, CRC), and the values go into the [`TcuInputs`]. Rejected, repeated (stale) and
//!   implausible frames are counted and never applied.
//! - [`CanTcu::tick`] as often as the caller likes (at least once per TCU cycle): supervision
//!   poll, the logic steps once per `cycle_us`, and every TCU frame due is encoded with its
//!   own alive counter and CRC through a [`Transmitter`].
//!
//! # Link states (how it falls back and recovers)
//! - **Waiting** (start): until every control-relevant BENCH message (all but
//!   `BENCH_Status`) has arrived once with a valid CRC, the logic does not step and the TCU
//!   sends nothing, so a TCU started before the bench does not act on zeros.
//! - **Ok**: normal operation.
//! - **Lost**: a supervised BENCH message timed out (`timeout_cycles` of its cycle time) or
//!   failed its E2E checks `corrupt_after` times in a row. The TCU sets
//!   [`faults::BENCH_SILENT`] (the `TcuFaultBusRx` flag of `TCU_Status`) and enters its safe
//!   state: clutches open, forks to neutral, torque request released. It keeps sending, so
//!   the bench sees a live TCU in phase Safe.
//! - **Recovering**: every supervised message is valid again; once that has lasted
//!   `recovery_ms` without a new failure, the logic is reset (as after a restart: latched
//!   faults cleared, phase Neutral, then launch or drive-away in the gear that suits the
//!   vehicle speed) and the link is Ok again. Any failure meanwhile goes back to Lost.

mod frames;
pub mod node;
pub mod sil_node;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use dct_can::{
    FaultConfig, FaultConfigError, FaultKind, FaultSpec, PeerHealth, RxSupervisor,
    SupervisionConfig, SupervisionSummary, Transmitter, TxCounts,
};
use dct_messages::{BenchStatus, LayerMismatch, TcuStatus};
use dct_signals::{Codec, Frame, NODE_BENCH, NODE_TCU};

use crate::config::TcuConfig;
use crate::controller::{faults, shaft_of, ShiftPhase, Tcu, TcuInputs, TcuOutputs};

/// Settings of the CAN wrapper (serde; unknown fields rejected).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanTcuConfig {
    /// Control cycle of the logic, µs of TCU time. 1 ms: half the clutch command period,
    /// so each 2 ms `TCU_ClutchCmd` carries a set-point at most 1 ms old.
    pub cycle_us: u64,
    /// Supervision of the bench's frames.
    pub supervision: SupervisionConfig,
    /// Bench frames must be healthy this long before the TCU leaves its safe state, ms.
    pub recovery_ms: f64,
    /// Faults injected on the TCU's own frames (fault scenarios, tests).
    pub faults: FaultConfig,
}

impl Default for CanTcuConfig {
    fn default() -> Self {
        Self {
            cycle_us: 1000,
            supervision: SupervisionConfig::default(),
            recovery_ms: 200.0,
            faults: FaultConfig::default(),
        }
    }
}

/// Why a [`CanTcu`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum CanTcuError {
    #[error("the DBC does not fit the TCU: {0}")]
    Layer(#[from] LayerMismatch),
    #[error("fault injection on the TCU's frames: {0}")]
    Fault(#[from] FaultConfigError),
    #[error("CAN TCU config: {0}")]
    Config(String),
}

/// State of the TCU's view of the bench (see the module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchLink {
    #[default]
    Waiting,
    Ok,
    Lost,
    Recovering,
}

/// What the wrapper did with the bench's frames and its own logic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CanTcuCounts {
    /// Logic steps.
    pub steps: u64,
    /// Frames whose values went into the inputs.
    pub frames_applied: u64,
    /// Valid frames with a repeated alive counter: stale, not applied.
    pub frames_stale: u64,
    /// Frames the decoder or supervisor refused (CRC, length, unknown id).
    pub frames_rejected: u64,
    /// Valid frames carrying a value outside its value table: not applied.
    pub frames_invalid: u64,
    /// Analog values outside their DBC range, clamped.
    pub values_clamped: u64,
    /// Times the link went Lost.
    pub lost_events: u64,
    /// Times the link recovered (logic reset).
    pub recoveries: u64,
    /// TCU time spent Lost or Recovering, s.
    pub time_lost_s: f64,
}

/// Summary of a CAN TCU run (for `summary.json` and the `dct-tcu` report).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CanTcuSummary {
    pub link: BenchLink,
    pub counts: CanTcuCounts,
    pub tx: TxCounts,
    /// Receive supervision of the bench's frames.
    pub supervision: SupervisionSummary,
    pub final_phase: ShiftPhase,
    pub final_gear: u8,
    /// The last `BENCH_Status` received.
    pub bench_status: Option<BenchStatus>,
}

/// Faults that silence the TCU from `start_s` (TCU time) on: every periodic frame it sends
/// is dropped. For "the TCU falls silent" scenarios, in process or in `dct-tcu`.
pub fn silent_from(codec: &Codec, start_s: f64) -> FaultConfig {
    // Open-ended in practice: a window of ~11.6 days of TCU time.
    let end_s = start_s + 1e6;
    FaultConfig {
        faults: codec
            .messages_sent_by(NODE_TCU)
            .filter(|m| m.def().cycle_time_ms.is_some())
            .map(|m| FaultSpec {
                message: m.name().to_string(),
                start_s,
                end_s,
                fault: FaultKind::Drop,
            })
            .collect(),
    }
}

/// BENCH messages the logic needs before it may step: all of [`frames::BENCH_MESSAGES`]
/// but `BENCH_Status`.
const REQUIRED: u8 = 0b0011_1111;

/// The reference TCU on the bus.
pub struct CanTcu {
    codec: Arc<Codec>,
    logic: Tcu,
    tx: Transmitter,
    rx: RxSupervisor,
    health: Arc<PeerHealth>,
    cycle_us: u64,
    recovery_us: u64,
    inputs: TcuInputs,
    out: TcuOutputs,
    prev_target_gear: u8,
    /// The fault flags of `TCU_Status` (its gear and phase come from `out` when sent).
    status_flags: TcuStatus,
    /// Bit per BENCH message (order of [`frames::BENCH_MESSAGES`]) received valid at
    /// least once.
    seen: u8,
    link: BenchLink,
    healthy_since_us: u64,
    lost_since_us: u64,
    next_step_us: Option<u64>,
    last_tick_us: Option<u64>,
    bench_status: Option<BenchStatus>,
    counts: CanTcuCounts,
}

impl CanTcu {
    /// Wraps a new [`Tcu`] with calibration `tcu`.
    pub fn new(codec: Arc<Codec>, tcu: TcuConfig, cfg: CanTcuConfig) -> Result<Self, CanTcuError> {
        if cfg.cycle_us == 0 || cfg.cycle_us > 100_000 {
            return Err(CanTcuError::Config(format!(
                "cycle_us must be within 1..=100000, got {}",
                cfg.cycle_us
            )));
        }
        if !(cfg.recovery_ms.is_finite() && cfg.recovery_ms >= 0.0) {
            return Err(CanTcuError::Config(format!(
                "recovery_ms must be zero or positive, got {}",
                cfg.recovery_ms
            )));
        }
        dct_messages::check_codec(&codec)?;
        let tx = Transmitter::new(codec.clone(), NODE_TCU, &cfg.faults)?;
        let rx = RxSupervisor::new(codec.clone(), NODE_BENCH, cfg.supervision.clone());
        let health = rx.health();
        Ok(Self {
            codec,
            logic: Tcu::new(tcu),
            tx,
            rx,
            health,
            cycle_us: cfg.cycle_us,
            recovery_us: (cfg.recovery_ms * 1000.0) as u64,
            inputs: TcuInputs::default(),
            out: TcuOutputs::default(),
            prev_target_gear: 0,
            status_flags: TcuStatus::default(),
            seen: 0,
            link: BenchLink::Waiting,
            healthy_since_us: 0,
            lost_since_us: 0,
            next_step_us: None,
            last_tick_us: None,
            bench_status: None,
            counts: CanTcuCounts::default(),
        })
    }

    pub fn codec(&self) -> &Arc<Codec> {
        &self.codec
    }

    /// The logic inside.
    pub fn logic(&self) -> &Tcu {
        &self.logic
    }

    /// The inputs as the bench's frames last gave them.
    pub fn inputs(&self) -> &TcuInputs {
        &self.inputs
    }

    /// The outputs of the last logic step: what the TCU frames carry.
    pub fn outputs(&self) -> &TcuOutputs {
        &self.out
    }

    /// The status the next `TCU_Status` frame carries.
    pub fn status(&self) -> TcuStatus {
        frames::status(&self.out, &self.status_flags)
    }

    pub fn link(&self) -> BenchLink {
        self.link
    }

    /// Supervision flags of the bench's frames (lock-free, for other threads).
    pub fn health(&self) -> Arc<PeerHealth> {
        self.health.clone()
    }

    /// When the logic steps next, TCU µs (`None` while Waiting).
    pub fn next_step_us(&self) -> Option<u64> {
        self.next_step_us
    }

    pub fn cycle_us(&self) -> u64 {
        self.cycle_us
    }

    pub fn counts(&self) -> CanTcuCounts {
        self.counts
    }

    /// The run summary (allocates: call at the end or off the control path).
    pub fn summary(&self) -> CanTcuSummary {
        CanTcuSummary {
            link: self.link,
            counts: self.counts,
            tx: self.tx.counts(),
            supervision: self.rx.summary(),
            final_phase: self.out.phase,
            final_gear: self.out.current_gear,
            bench_status: self.bench_status,
        }
    }

    /// One received frame at TCU time `now_us`. Never fails: what is refused is counted.
    pub fn on_rx(&mut self, now_us: u64, frame: &Frame) {
        let accepted = match self.rx.on_frame(now_us, frame) {
            Ok(a) => a,
            Err(_) => {
                self.counts.frames_rejected += 1;
                return;
            }
        };
        let Some(bit) = frames::bench_bit(frame) else {
            // A valid frame of a message the bench does not send (another TCU, an echo).
            return;
        };
        if !accepted.is_fresh() {
            self.counts.frames_stale += 1;
            return;
        }
        let clamped = &mut self.counts.values_clamped;
        if frames::apply(frame, &mut self.inputs, &mut self.bench_status, clamped) {
            self.seen |= bit;
            self.counts.frames_applied += 1;
        } else {
            self.counts.frames_invalid += 1;
        }
    }

    /// One call at TCU time `now_us`: supervision, link state, a logic step when one is
    /// due, and the TCU frames due, handed to `emit`. No allocation.
    pub fn tick(&mut self, now_us: u64, emit: impl FnMut(Frame)) {
        self.rx.poll(now_us);
        if matches!(self.link, BenchLink::Lost | BenchLink::Recovering) {
            let since = self.last_tick_us.unwrap_or(now_us);
            self.counts.time_lost_s += now_us.saturating_sub(since) as f64 * 1e-6;
        }
        self.last_tick_us = Some(now_us);
        self.update_link(now_us);
        if self.link == BenchLink::Waiting {
            return;
        }
        let next = *self.next_step_us.get_or_insert(now_us);
        if now_us >= next {
            self.step(now_us);
            // Late calls step once and realign, like the transmit schedule.
            let behind = (now_us - next) / self.cycle_us;
            self.next_step_us = Some(next + (behind + 1) * self.cycle_us);
        }
        let (out, flags) = (&self.out, &self.status_flags);
        self.tx.tick(
            now_us,
            |_, p| {
                if let Some(msg) = frames::tcu_message(p.frame(), out, flags) {
                    msg.fill(p);
                }
            },
            emit,
        );
    }

    fn update_link(&mut self, now_us: u64) {
        let healthy = self.health.is_healthy();
        self.link = match self.link {
            BenchLink::Waiting if self.seen & REQUIRED == REQUIRED => {
                if healthy {
                    BenchLink::Ok
                } else {
                    self.lose(now_us)
                }
            }
            BenchLink::Waiting => BenchLink::Waiting,
            BenchLink::Ok if !healthy => self.lose(now_us),
            BenchLink::Ok => BenchLink::Ok,
            BenchLink::Lost if healthy => {
                self.healthy_since_us = now_us;
                self.recovered_or(BenchLink::Recovering, now_us)
            }
            BenchLink::Lost => BenchLink::Lost,
            BenchLink::Recovering if !healthy => BenchLink::Lost,
            BenchLink::Recovering => self.recovered_or(BenchLink::Recovering, now_us),
        };
    }

    fn lose(&mut self, now_us: u64) -> BenchLink {
        self.counts.lost_events += 1;
        self.lost_since_us = now_us;
        tracing::warn!(now_us, "bench frames lost: TCU safe state");
        self.logic.set_external_faults(faults::BENCH_SILENT);
        self.logic.enter_safe_state();
        BenchLink::Lost
    }

    fn recovered_or(&mut self, otherwise: BenchLink, now_us: u64) -> BenchLink {
        if now_us.saturating_sub(self.healthy_since_us) < self.recovery_us {
            return otherwise;
        }
        tracing::info!(
            now_us,
            lost_for_us = now_us - self.lost_since_us,
            "bench frames back: TCU restarts"
        );
        self.counts.recoveries += 1;
        self.logic.reset();
        self.logic.set_external_faults(0);
        BenchLink::Ok
    }

    fn step(&mut self, now_us: u64) {
        self.inputs.time_s = now_us as f64 * 1e-6;
        let before = self.out.faults;
        self.prev_target_gear = self.out.target_gear;
        self.out = *self.logic.step(&self.inputs);
        self.counts.steps += 1;
        self.update_status_faults(before);
    }

    /// Maps the logic's fault bits to the status frame's per-actuator flags. A timeout is
    /// charged to the shaft of the gear that was being shifted to when it struck.
    fn update_status_faults(&mut self, before: u8) {
        let now = self.out.faults;
        let new = now & !before;
        let shaft = shaft_of(self.prev_target_gear);
        let f = &mut self.status_flags;
        if new & faults::PRESELECT_TIMEOUT != 0 {
            if shaft == 0 {
                f.tcu_fault_sync_odd = true;
            } else {
                f.tcu_fault_sync_even = true;
            }
        }
        if new & faults::INERTIA_TIMEOUT != 0 {
            if shaft == 0 {
                f.tcu_fault_clutch1 = true;
            } else {
                f.tcu_fault_clutch2 = true;
            }
        }
        if now & faults::PRESELECT_TIMEOUT == 0 {
            f.tcu_fault_sync_odd = false;
            f.tcu_fault_sync_even = false;
        }
        if now & faults::INERTIA_TIMEOUT == 0 {
            f.tcu_fault_clutch1 = false;
            f.tcu_fault_clutch2 = false;
        }
        f.tcu_fault_sensor = now & faults::INPUT_IMPLAUSIBLE != 0;
        f.tcu_fault_bus_rx = now & faults::BENCH_SILENT != 0;
        f.tcu_fault_internal = now & faults::REVERSE_UNAVAILABLE != 0;
    }
}

#[cfg(test)]
mod tests;
