//! The bench's end of the bus, on the simulation thread: plant outputs and the driver go out
//! as BENCH frames, the TCU's frames come back as actuator commands for the plant.
//!
//! Per tick, with simulated time in µs:
//! 1. [`BenchFrames::on_rx`] for every frame that arrived: decode, E2E and timeout
//!    supervision of the TCU's messages. Refused frames (CRC, length, unknown id), stale
//!    ones (repeated alive counter) and implausible ones (a value outside its value table)
//!    are counted, never applied, never fatal.
//! 2. [`BenchFrames::commands`]: the actuator commands in force, the TCU's reported status,
//!    and where the commands come from ([`CommandSource`]).
//! 3. The plant steps with [`BenchCommands::plant_inputs`].
//! 4. [`BenchFrames::transmit`]: every BENCH frame due this tick, with alive counter, CRC and
//!    the scenario's fault injection.
//!
//! None of these allocate; [`BenchFrames::summary`] does (call it at the end). The frames
//! are `dct_messages`' structs, generated from the DBC; [`meaning`] maps them to and from
//! the plant's and the TCU's quantities.
//!
//! # Which commands are in force
//! - Each command message (`TCU_ClutchCmd`, `TCU_SyncCmd`, `TCU_EngineTorqueReq`) is applied
//!   when a valid, fresh frame of it arrives, and held until the next one.
//! - **Waiting**: until each has arrived once, the missing ones are the initial commands
//!   ([`ActuatorCommands::idle`] unless [`BenchFrames::with_initial_commands`] says
//!   otherwise: clutches open, zero fork force, so the sleeves stay where the scenario put
//!   them, no torque request).
//! - **Holding**: a TCU message timed out (its supervision timeout, `timeout_cycles` of its
//!   cycle time, plus the start-up grace before its first frame) or failed E2E
//!   `corrupt_after` times in a row: the last valid commands stay in force for
//!   [`FallbackConfig::hold_ms`].
//! - **Safe**: after that, and for as long as the TCU stays silent or corrupt, the bench's
//!   safe state: clutches open, both forks to neutral with
//!   [`FallbackConfig::safe_fork_force_n`], no torque request. Also whenever the watchdog
//!   asks for it ([`BenchFrames::set_forced_safe`]).
//! - **Live** again as soon as every TCU message is valid again (the TCU restarts itself).

pub mod meaning;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use dct_can::{
    FaultConfig, FaultConfigError, PeerHealth, RxSupervisor, SupervisionConfig, SupervisionSummary,
    Transmitter, TxCounts,
};
use dct_messages::{BusMessage, LayerMismatch};
use dct_model::{DriveLineInputs, DriveLineOutputs, SynchroCommand};
use dct_scenario::DriverSample;
use dct_signals::{Codec, Frame, NODE_BENCH, NODE_TCU};
use dct_tcu::{ShiftPhase, SyncCommand, TcuOutputs};

pub use meaning::{BenchState, BenchStatus, StatusFaults, TcuStatus};

/// What the bench does when the TCU's frames stop (serde; unknown fields rejected).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FallbackConfig {
    /// The last valid commands are held this long after the TCU went silent or corrupt,
    /// ms, before the safe state. 20 ms: one `TCU_Status` period, past the 6 ms clutch
    /// command timeout.
    pub hold_ms: f64,
    /// Fork force that moves both sleeves to neutral in the safe state, N.
    pub safe_fork_force_n: f64,
}

impl Default for FallbackConfig {
    fn default() -> Self {
        Self {
            hold_ms: 20.0,
            safe_fork_force_n: 600.0,
        }
    }
}

/// Why [`BenchFrames`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    #[error("the DBC does not fit the bench: {0}")]
    Layer(#[from] LayerMismatch),
    #[error("fault injection: {0}")]
    Fault(#[from] FaultConfigError),
    #[error("bench fallback: {0}")]
    Fallback(String),
}

/// The TCU's actuator commands: the plant's inputs without the driver.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActuatorCommands {
    /// Clamp-force targets of clutch 1 and 2, N.
    pub clutch_force_cmd_n: [f64; 2],
    /// Odd shaft, even shaft.
    pub synchro: [SynchroCommand; 2],
    /// Engine torque reduction, N m (≥ 0).
    pub torque_reduction_nm: f64,
}

impl ActuatorCommands {
    /// Clutches open, zero fork force (the sleeves stay where they are), no torque request.
    pub fn idle() -> Self {
        Self::default()
    }

    /// The bench's safe state: clutches open, forks to neutral, no torque request.
    pub fn safe(fork_force_n: f64) -> Self {
        Self {
            clutch_force_cmd_n: [0.0; 2],
            synchro: [SynchroCommand {
                target_gear: 0,
                fork_force_n,
            }; 2],
            torque_reduction_nm: 0.0,
        }
    }

    /// The plant's inputs: these commands and the driver.
    pub fn plant_inputs(&self, d: &DriverSample) -> DriveLineInputs {
        DriveLineInputs {
            clutch_force_cmd_n: self.clutch_force_cmd_n,
            synchro: self.synchro,
            pedal: d.pedal,
            brake: d.brake,
            torque_reduction_nm: self.torque_reduction_nm,
        }
    }
}

/// Where the commands in force come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CommandSource {
    /// Not every command message has arrived yet: the missing ones are the initial ones.
    #[default]
    Waiting,
    /// The TCU's latest commands.
    Live,
    /// The TCU is silent or corrupt: the last valid commands, for `hold_ms`.
    Holding,
    /// The bench's safe state.
    Safe,
}

/// What [`BenchFrames::commands`] gives each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchCommands {
    pub actuators: ActuatorCommands,
    pub source: CommandSource,
    /// The TCU's last valid status; `None` before the first one.
    pub tcu: Option<TcuStatus>,
    /// A TCU message is in timeout.
    pub tcu_silent: bool,
    /// A TCU message failed E2E `corrupt_after` times in a row.
    pub tcu_corrupt: bool,
}

impl BenchCommands {
    /// The plant's inputs: the commands in force and the driver.
    pub fn plant_inputs(&self, d: &DriverSample) -> DriveLineInputs {
        self.actuators.plant_inputs(d)
    }

    /// The same as the reference TCU's outputs, for phase tracking and reports. The fault
    /// bits are what the status flags stand for ([`StatusFaults::to_tcu_bits`]); before the
    /// first status the phase is `Neutral` in gear 0.
    pub fn tcu_outputs(&self) -> TcuOutputs {
        let s = self.tcu.unwrap_or_default();
        TcuOutputs {
            clutch_force_cmd_n: self.actuators.clutch_force_cmd_n,
            sync: self.actuators.synchro.map(|c| SyncCommand {
                target_gear: c.target_gear,
                fork_force_n: c.fork_force_n,
            }),
            torque_reduction_nm: self.actuators.torque_reduction_nm,
            current_gear: s.current_gear,
            target_gear: s.target_gear,
            phase: if self.tcu.is_some() {
                s.phase
            } else {
                ShiftPhase::Neutral
            },
            faults: s.faults.to_tcu_bits(),
        }
    }
}

/// Counts of what was received and applied.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RxCounts {
    /// Frames whose values were applied.
    pub applied: u64,
    /// Refused by the decoder or supervisor (CRC, length, unknown id).
    pub rejected: u64,
    /// Valid but with a repeated alive counter: stale, not applied.
    pub stale: u64,
    /// Valid but with a value outside its value table: not applied.
    pub invalid: u64,
    /// Analog values outside their DBC range, clamped.
    pub values_clamped: u64,
    /// Valid frames of messages the TCU does not send.
    pub foreign: u64,
}

/// Counts of the fallback.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FallbackCounts {
    /// Simulated time of the first TCU command frame, s.
    pub first_command_s: Option<f64>,
    /// Times the TCU was lost (Holding entered).
    pub hold_events: u64,
    /// Times the safe state was entered.
    pub safe_events: u64,
    /// Simulated time in the safe state, s.
    pub time_safe_s: f64,
}

/// The bus side of a run, for `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchFramesSummary {
    pub rx: RxCounts,
    pub tx: TxCounts,
    pub fallback: FallbackCounts,
    /// Receive supervision of the TCU's frames.
    pub supervision: SupervisionSummary,
    pub source_at_end: CommandSource,
    pub last_tcu_status: Option<TcuStatus>,
}

/// Bits of [`BenchFrames::seen`]: the three command messages.
const SEEN_CLUTCH: u8 = 1;
const SEEN_SYNC: u8 = 2;
const SEEN_TORQUE: u8 = 4;
const SEEN_ALL: u8 = SEEN_CLUTCH | SEEN_SYNC | SEEN_TORQUE;

/// The bench's end of the bus (see the module documentation).
pub struct BenchFrames {
    codec: Arc<Codec>,
    tx: Transmitter,
    rx: RxSupervisor,
    health: Arc<PeerHealth>,
    fallback: FallbackConfig,
    hold_us: u64,
    /// The latest valid commands (the initial ones until each message arrives).
    held: ActuatorCommands,
    status: Option<TcuStatus>,
    seen: u8,
    forced_safe: bool,
    source: CommandSource,
    lost_since_us: Option<u64>,
    last_commands_us: Option<u64>,
    rx_counts: RxCounts,
    fallback_counts: FallbackCounts,
}

impl BenchFrames {
    /// The bench's frames on `codec`, with `faults` injected on them and the TCU's frames
    /// supervised with `supervision`; the default [`FallbackConfig`].
    pub fn new(
        codec: Arc<Codec>,
        faults: FaultConfig,
        supervision: SupervisionConfig,
    ) -> Result<Self, FramesError> {
        dct_messages::check_codec(&codec)?;
        let tx = Transmitter::new(codec.clone(), NODE_BENCH, &faults)?;
        let rx = RxSupervisor::new(codec.clone(), NODE_TCU, supervision);
        let health = rx.health();
        let fallback = FallbackConfig::default();
        Ok(Self {
            hold_us: (fallback.hold_ms * 1000.0) as u64,
            fallback,
            codec,
            tx,
            rx,
            health,
            held: ActuatorCommands::idle(),
            status: None,
            seen: 0,
            forced_safe: false,
            source: CommandSource::Waiting,
            lost_since_us: None,
            last_commands_us: None,
            rx_counts: RxCounts::default(),
            fallback_counts: FallbackCounts::default(),
        })
    }

    /// Another fallback behaviour.
    pub fn with_fallback(mut self, fallback: FallbackConfig) -> Result<Self, FramesError> {
        if !(fallback.hold_ms.is_finite() && fallback.hold_ms >= 0.0) {
            return Err(FramesError::Fallback(format!(
                "hold_ms must be zero or positive, got {}",
                fallback.hold_ms
            )));
        }
        if !(fallback.safe_fork_force_n.is_finite() && fallback.safe_fork_force_n > 0.0) {
            return Err(FramesError::Fallback(format!(
                "safe_fork_force_n must be positive, got {}",
                fallback.safe_fork_force_n
            )));
        }
        self.hold_us = (fallback.hold_ms * 1000.0) as u64;
        self.fallback = fallback;
        Ok(self)
    }

    /// The commands in force before the TCU's first frames (default
    /// [`ActuatorCommands::idle`]).
    pub fn with_initial_commands(mut self, initial: ActuatorCommands) -> Self {
        self.held = initial;
        self
    }

    pub fn codec(&self) -> &Arc<Codec> {
        &self.codec
    }

    /// Supervision flags of the TCU's frames, for the watchdog thread.
    pub fn health(&self) -> Arc<PeerHealth> {
        self.health.clone()
    }

    /// The TCU's cyclic messages as the bench times them out, with their frame ids
    /// (identifier, extended).
    pub fn supervised(&self) -> Vec<(dct_can::PeerTimeout, u32, bool)> {
        self.rx
            .peer_timeouts()
            .into_iter()
            .filter_map(|t| {
                let m = self.codec.messages().find(|m| m.name() == t.message)?;
                Some((t, m.def().id, m.def().extended))
            })
            .collect()
    }

    /// The watchdog's safe-state policy: while set, the safe state is in force whatever
    /// the TCU sends.
    pub fn set_forced_safe(&mut self, on: bool) {
        self.forced_safe = on;
    }

    /// One received frame at simulated time `now_us`.
    pub fn on_rx(&mut self, now_us: u64, frame: &Frame) {
        let accepted = match self.rx.on_frame(now_us, frame) {
            Ok(a) => a,
            Err(_) => {
                self.rx_counts.rejected += 1;
                return;
            }
        };
        if !accepted.is_fresh() {
            self.rx_counts.stale += 1;
            return;
        }
        match self.apply(frame) {
            Some(true) => {
                self.rx_counts.applied += 1;
                if self.seen & SEEN_ALL != 0 && self.fallback_counts.first_command_s.is_none() {
                    self.fallback_counts.first_command_s = Some(now_us as f64 * 1e-6);
                }
            }
            Some(false) => self.rx_counts.invalid += 1,
            None => self.rx_counts.foreign += 1,
        }
    }

    /// Applies a TCU frame: `Some(true)` applied, `Some(false)` invalid, `None` not a TCU
    /// message.
    fn apply(&mut self, frame: &Frame) -> Option<bool> {
        let Ok(decoded) = BusMessage::decode(frame) else {
            return Some(false);
        };
        use BusMessage as M;
        if !matches!(
            decoded.value,
            M::TcuClutchCmd(_) | M::TcuSyncCmd(_) | M::TcuEngineTorqueReq(_) | M::TcuStatus(_)
        ) {
            return None;
        }
        let Some(msg) = decoded.usable(&mut self.rx_counts.values_clamped) else {
            return Some(false);
        };
        match msg {
            M::TcuClutchCmd(m) => {
                self.held.clutch_force_cmd_n = [m.clutch1_force_target_n, m.clutch2_force_target_n];
                self.seen |= SEEN_CLUTCH;
            }
            M::TcuSyncCmd(m) => {
                self.held.synchro = [
                    SynchroCommand {
                        target_gear: m.sync_odd_target_gear.number(),
                        fork_force_n: m.sync_odd_fork_force_n,
                    },
                    SynchroCommand {
                        target_gear: m.sync_even_target_gear.number(),
                        fork_force_n: m.sync_even_fork_force_n,
                    },
                ];
                self.seen |= SEEN_SYNC;
            }
            M::TcuEngineTorqueReq(m) => {
                // The reduction is in force only while the intervention is active.
                self.held.torque_reduction_nm = if m.torque_intervention_active {
                    m.torque_reduction_req_nm
                } else {
                    0.0
                };
                self.seen |= SEEN_TORQUE;
            }
            M::TcuStatus(m) => self.status = Some(TcuStatus::from(&m)),
            _ => return None,
        }
        Some(true)
    }

    /// The commands in force at simulated time `now_us`; call once per tick, after the
    /// tick's [`BenchFrames::on_rx`] calls.
    pub fn commands(&mut self, now_us: u64) -> BenchCommands {
        self.rx.poll(now_us);
        let (silent, corrupt) = (self.health.is_silent(), self.health.is_corrupt());
        let lost = silent || corrupt;
        if lost && self.lost_since_us.is_none() {
            self.lost_since_us = Some(now_us);
            self.fallback_counts.hold_events += 1;
        } else if !lost {
            self.lost_since_us = None;
        }
        let source = if self.forced_safe
            || self
                .lost_since_us
                .is_some_and(|t| now_us.saturating_sub(t) >= self.hold_us)
        {
            CommandSource::Safe
        } else if lost {
            CommandSource::Holding
        } else if self.seen & SEEN_ALL == SEEN_ALL {
            CommandSource::Live
        } else {
            CommandSource::Waiting
        };
        if source == CommandSource::Safe {
            if self.source != CommandSource::Safe {
                self.fallback_counts.safe_events += 1;
            } else if let Some(t) = self.last_commands_us {
                self.fallback_counts.time_safe_s += now_us.saturating_sub(t) as f64 * 1e-6;
            }
        }
        self.source = source;
        self.last_commands_us = Some(now_us);
        let actuators = if source == CommandSource::Safe {
            ActuatorCommands::safe(self.fallback.safe_fork_force_n)
        } else {
            self.held
        };
        BenchCommands {
            actuators,
            source,
            tcu: self.status,
            tcu_silent: silent,
            tcu_corrupt: corrupt,
        }
    }

    /// Every BENCH frame due at simulated time `now_us`, built from the plant's outputs,
    /// the driver and the bench's status, handed to `emit`.
    pub fn transmit(
        &mut self,
        now_us: u64,
        plant: &DriveLineOutputs,
        driver: &DriverSample,
        status: &BenchStatus,
        emit: impl FnMut(Frame),
    ) {
        self.tx.tick(
            now_us,
            |_, p| {
                if let Some(m) = meaning::bench_message(p.frame(), plant, driver, status) {
                    m.fill(p);
                }
            },
            emit,
        );
    }

    /// The simulated time the next bench frame is due at the earliest, µs (periodic or
    /// delayed by a fault); None when there is none.
    pub fn next_frames_due_us(&self) -> Option<u64> {
        self.tx.next_due_us()
    }

    /// The run summary (allocates: call at the end or off the simulation thread).
    pub fn summary(&self) -> BenchFramesSummary {
        BenchFramesSummary {
            rx: self.rx_counts,
            tx: self.tx.counts(),
            fallback: self.fallback_counts,
            supervision: self.rx.summary(),
            source_at_end: self.source,
            last_tcu_status: self.status,
        }
    }
}
