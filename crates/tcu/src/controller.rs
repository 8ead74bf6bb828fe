//! The shift controller: launch, running, pre-selection, clutch crossing (torque phase), inertia
//! phase, neutral and safe state. Inputs are physical signals; so are the outputs.

use crate::config::{ShiftStrategy, TcuConfig};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Driver's selector lever.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum DriverLever {
    #[serde(rename = "P")]
    Park,
    #[serde(rename = "R")]
    Reverse,
    #[serde(rename = "N")]
    Neutral,
    #[default]
    #[serde(rename = "D")]
    Drive,
    #[serde(rename = "M")]
    Manual,
}

/// What the TCU is doing; reported in its status frame and used to cut runs into phases.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShiftPhase {
    #[default]
    Neutral,
    Launch,
    Running,
    Preselect,
    Crossing,
    Inertia,
    Safe,
}

impl ShiftPhase {
    pub fn name(self) -> &'static str {
        match self {
            ShiftPhase::Neutral => "neutral",
            ShiftPhase::Launch => "launch",
            ShiftPhase::Running => "running",
            ShiftPhase::Preselect => "preselect",
            ShiftPhase::Crossing => "crossing",
            ShiftPhase::Inertia => "inertia",
            ShiftPhase::Safe => "safe",
        }
    }
}

/// Synchroniser feedback per shaft.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SyncFeedback {
    /// Gear locked on the shaft (0: none).
    pub engaged_gear: u8,
    pub synchronising: bool,
}

/// Sensor values the TCU reads (bench -> TCU frames, or the plant directly in lockstep).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TcuInputs {
    pub time_s: f64,
    pub engine_speed_rad_s: f64,
    /// Engine's actual (mean) torque (N m).
    pub engine_torque_nm: f64,
    /// Accelerator pedal 0..1.
    pub pedal: f64,
    /// Brake pedal 0..1.
    pub brake: f64,
    /// Odd and even input (primary) shaft speeds (rad/s).
    pub input_shaft_speed_rad_s: [f64; 2],
    /// Differential (output) speed (rad/s).
    pub output_speed_rad_s: f64,
    pub vehicle_speed_m_s: f64,
    pub clutch_force_n: [f64; 2],
    pub sync: [SyncFeedback; 2],
    pub lever: DriverLever,
    pub paddle_up: bool,
    pub paddle_down: bool,
}

/// Command to one shaft's synchroniser.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SyncCommand {
    pub target_gear: u8,
    pub fork_force_n: f64,
}

/// Fault flags of the TCU status.
pub mod faults {
    pub const PRESELECT_TIMEOUT: u8 = 1;
    pub const INERTIA_TIMEOUT: u8 = 2;
    pub const REVERSE_UNAVAILABLE: u8 = 4;
    /// Set by the CAN wrapper when the bench's frames stop or fail E2E.
    pub const BENCH_SILENT: u8 = 8;
    pub const INPUT_IMPLAUSIBLE: u8 = 16;
}

/// Actuator commands and status.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TcuOutputs {
    pub clutch_force_cmd_n: [f64; 2],
    pub sync: [SyncCommand; 2],
    pub torque_reduction_nm: f64,
    pub current_gear: u8,
    pub target_gear: u8,
    pub phase: ShiftPhase,
    pub faults: u8,
}

/// Shaft index (0 odd, 1 even) of a gear 1..=6.
pub fn shaft_of(gear: u8) -> usize {
    usize::from(gear.saturating_sub(1) % 2)
}

/// The reference TCU.
#[derive(Debug, Clone)]
pub struct Tcu {
    cfg: TcuConfig,
    gear: u8,
    next_gear: u8,
    phase: ShiftPhase,
    phase_start_s: f64,
    upshift: bool,
    /// A scheduled upshift pre-selected early: the crossing waits for the upshift speed.
    await_upshift_speed: bool,
    launch_force_n: f64,
    /// Filtered engine acceleration (rpm/s) and the last speed seen (rpm, time s).
    engine_accel_rpm_s: f64,
    last_engine: Option<(f64, f64)>,
    paddle_up_before: bool,
    paddle_down_before: bool,
    faults: u8,
    out: TcuOutputs,
}

const RPM: f64 = PI / 30.0;

/// Every speed and the pedal are finite numbers (a NaN or an infinity is a sensor fault).
fn inputs_plausible(i: &TcuInputs) -> bool {
    i.engine_speed_rad_s.is_finite()
        && i.input_shaft_speed_rad_s.iter().all(|w| w.is_finite())
        && i.vehicle_speed_m_s.is_finite()
        && i.pedal.is_finite()
}

impl Tcu {
    pub fn new(cfg: TcuConfig) -> Tcu {
        Tcu {
            cfg,
            gear: 1,
            next_gear: 1,
            phase: ShiftPhase::Neutral,
            phase_start_s: 0.0,
            upshift: true,
            await_upshift_speed: false,
            launch_force_n: 0.0,
            engine_accel_rpm_s: 0.0,
            last_engine: None,
            paddle_up_before: false,
            paddle_down_before: false,
            faults: 0,
            out: TcuOutputs::default(),
        }
    }

    pub fn config(&self) -> &TcuConfig {
        &self.cfg
    }

    /// Clutches open, forks to neutral, torque request released; stays until `reset`.
    pub fn enter_safe_state(&mut self) {
        self.phase = ShiftPhase::Safe;
    }

    pub fn reset(&mut self) {
        *self = Tcu::new(self.cfg.clone());
    }

    /// Sets fault flags from outside (the CAN wrapper's supervision).
    pub fn set_external_faults(&mut self, flags: u8) {
        self.faults = (self.faults & !faults::BENCH_SILENT) | (flags & faults::BENCH_SILENT);
    }

    fn enter(&mut self, phase: ShiftPhase, now: f64) {
        self.phase = phase;
        self.phase_start_s = now;
    }

    fn upshift_rpm(&self, gear: u8, pedal: f64) -> f64 {
        let i = usize::from(gear - 1);
        let p = pedal.clamp(0.0, 1.0);
        self.cfg.upshift_rpm_light_pedal[i]
            + p * (self.cfg.upshift_rpm_full_pedal[i] - self.cfg.upshift_rpm_light_pedal[i])
    }

    fn closed(&self) -> f64 {
        self.cfg.clutch_closed_force_n
    }

    /// One control step.
    pub fn step(&mut self, i: &TcuInputs) -> &TcuOutputs {
        let now = i.time_s;
        let (paddle_up, paddle_down) = self.paddle_edges(i);
        let valid = inputs_plausible(i);
        if !valid {
            self.faults |= faults::INPUT_IMPLAUSIBLE;
        }
        self.filter_engine_acceleration(i, valid);
        if self.phase == ShiftPhase::Safe || !valid {
            self.out = self.safe_outputs();
            return &self.out;
        }
        let pedal = i.pedal.clamp(0.0, 1.0);
        self.follow_lever(i, now);
        let mut out = self.holding_outputs();
        match self.phase {
            ShiftPhase::Neutral => {
                out.sync[1 - shaft_of(self.gear)].target_gear = 0;
            }
            ShiftPhase::Safe => {}
            ShiftPhase::Launch => self.launch(i, pedal, now, &mut out),
            ShiftPhase::Running => self.running(i, pedal, (paddle_up, paddle_down), now, &mut out),
            ShiftPhase::Preselect => self.preselect(i, pedal, now, &mut out),
            ShiftPhase::Crossing => self.crossing(i, now, &mut out),
            ShiftPhase::Inertia => self.inertia(i, now, &mut out),
        }
        out.phase = self.phase;
        out.current_gear = self.gear;
        out.target_gear = if matches!(
            self.phase,
            ShiftPhase::Preselect | ShiftPhase::Crossing | ShiftPhase::Inertia
        ) {
            self.next_gear
        } else {
            self.gear
        };
        out.faults = self.faults;
        self.out = out;
        &self.out
    }

    /// Rising edges of the paddles since the last step.
    fn paddle_edges(&mut self, i: &TcuInputs) -> (bool, bool) {
        let up = i.paddle_up && !self.paddle_up_before;
        let down = i.paddle_down && !self.paddle_down_before;
        self.paddle_up_before = i.paddle_up;
        self.paddle_down_before = i.paddle_down;
        (up, down)
    }

    /// The engine's acceleration (rpm/s), first-order filtered; implausible inputs are skipped.
    fn filter_engine_acceleration(&mut self, i: &TcuInputs, valid: bool) {
        if !valid {
            return;
        }
        let now = i.time_s;
        if let Some((t0, rpm0)) = self.last_engine {
            let dt = now - t0;
            if dt > 0.0 {
                let rate = (i.engine_speed_rad_s / RPM - rpm0) / dt;
                self.engine_accel_rpm_s += (rate - self.engine_accel_rpm_s)
                    * (dt / self.cfg.acceleration_filter_s).min(1.0);
            }
        }
        self.last_engine = Some((now, i.engine_speed_rad_s / RPM));
    }

    /// Safe state: clutches open, both forks to neutral, no torque request.
    fn safe_outputs(&self) -> TcuOutputs {
        TcuOutputs {
            faults: self.faults,
            phase: ShiftPhase::Safe,
            current_gear: self.gear,
            target_gear: self.gear,
            sync: [SyncCommand {
                target_gear: 0,
                fork_force_n: self.cfg.fork_force_n,
            }; 2],
            ..TcuOutputs::default()
        }
    }

    /// P, N and R take the box to neutral (R is not available); D and M launch from neutral.
    fn follow_lever(&mut self, i: &TcuInputs, now: f64) {
        match i.lever {
            DriverLever::Park | DriverLever::Neutral | DriverLever::Reverse => {
                if i.lever == DriverLever::Reverse {
                    self.faults |= faults::REVERSE_UNAVAILABLE;
                }
                if self.phase != ShiftPhase::Neutral {
                    self.enter(ShiftPhase::Neutral, now);
                }
            }
            DriverLever::Drive | DriverLever::Manual => {
                if self.phase == ShiftPhase::Neutral {
                    self.gear = self.gear_for_speed(i);
                    self.next_gear = self.gear;
                    self.launch_force_n = 0.0;
                    self.enter(ShiftPhase::Launch, now);
                }
            }
        }
    }

    /// The active gear held, the other shaft as the strategy wants it, clutches open: what
    /// every phase starts from before it changes what it uses.
    fn holding_outputs(&self) -> TcuOutputs {
        let g = self.gear;
        let s = shaft_of(g);
        let fork = self.cfg.fork_force_n;
        let mut out = TcuOutputs {
            faults: self.faults,
            ..TcuOutputs::default()
        };
        out.sync[s] = SyncCommand {
            target_gear: g,
            fork_force_n: fork,
        };
        out.sync[1 - s] = SyncCommand {
            target_gear: self.idle_shaft_gear(g),
            fork_force_n: fork,
        };
        out
    }

    /// The next gear's fork command.
    fn engage_next(&self, out: &mut TcuOutputs) {
        let n = self.next_gear;
        out.sync[shaft_of(n)] = SyncCommand {
            target_gear: n,
            fork_force_n: self.cfg.fork_force_n,
        };
    }

    fn launch(&mut self, i: &TcuInputs, pedal: f64, now: f64, out: &mut TcuOutputs) {
        let g = self.gear;
        let s = shaft_of(g);
        let closed = self.closed();
        let engaged = i.sync[s].engaged_gear == g;
        let standing =
            pedal <= self.cfg.pedal_released && i.vehicle_speed_m_s < self.cfg.stop_speed_m_s;
        if !engaged || standing {
            self.launch_force_n = 0.0;
        } else {
            let target = (self.cfg.launch_min_engine_speed_rpm
                + pedal
                    * (self.cfg.launch_engine_speed_rpm - self.cfg.launch_min_engine_speed_rpm))
                * RPM;
            // Clutch torque = engine torque + a speed-error term: holds the engine at the
            // launch speed while the clutch slips (what a DCT launch controller does).
            let torque = i.engine_torque_nm.max(0.0)
                + self.cfg.launch_gain_n_s_rad
                    * self.cfg.clutch_torque_per_n_nm
                    * (i.engine_speed_rad_s - target);
            self.launch_force_n = (torque / self.cfg.clutch_torque_per_n_nm).clamp(0.0, closed);
            let slip = (i.engine_speed_rad_s - i.input_shaft_speed_rad_s[s]).abs();
            if slip < self.cfg.lock_slip_rad_s && i.vehicle_speed_m_s > 0.0 {
                self.enter(ShiftPhase::Running, now);
                self.launch_force_n = closed;
            }
        }
        out.clutch_force_cmd_n[s] = self.launch_force_n;
    }

    fn running(
        &mut self,
        i: &TcuInputs,
        pedal: f64,
        (paddle_up, paddle_down): (bool, bool),
        now: f64,
        out: &mut TcuOutputs,
    ) {
        let g = self.gear;
        out.clutch_force_cmd_n[shaft_of(g)] = self.closed();
        if pedal <= self.cfg.pedal_released && i.vehicle_speed_m_s < self.cfg.stop_speed_m_s {
            // Coming to rest: open the clutch and get ready to launch in 1st.
            self.gear = 1;
            self.next_gear = 1;
            self.launch_force_n = 0.0;
            self.enter(ShiftPhase::Launch, now);
        } else if let Some(next) = self.early_preselect(i, pedal) {
            self.next_gear = next;
            self.upshift = true;
            self.await_upshift_speed = true;
            self.enter(ShiftPhase::Preselect, now);
        } else if let Some(next) = self.shift_request(i, pedal, paddle_up, paddle_down) {
            self.next_gear = next;
            self.upshift = next > g;
            self.await_upshift_speed = false;
            let ready = i.sync[shaft_of(next)].engaged_gear == next;
            let phase = if ready {
                ShiftPhase::Crossing
            } else {
                ShiftPhase::Preselect
            };
            self.enter(phase, now);
        }
    }

    fn preselect(&mut self, i: &TcuInputs, pedal: f64, now: f64, out: &mut TcuOutputs) {
        let g = self.gear;
        out.clutch_force_cmd_n[shaft_of(g)] = self.closed();
        self.engage_next(out);
        let n = self.next_gear;
        let engaged = i.sync[shaft_of(n)].engaged_gear == n;
        let speed_reached =
            !self.await_upshift_speed || i.engine_speed_rad_s / RPM >= self.upshift_rpm(g, pedal);
        if engaged && speed_reached {
            self.enter(ShiftPhase::Crossing, now);
        } else if !engaged && now - self.phase_start_s > self.cfg.preselect_timeout_s {
            self.faults |= faults::PRESELECT_TIMEOUT;
            self.next_gear = g;
            self.enter(ShiftPhase::Running, now);
        }
    }

    fn crossing(&mut self, i: &TcuInputs, now: f64, out: &mut TcuOutputs) {
        self.engage_next(out);
        let s = shaft_of(self.gear);
        let ns = shaft_of(self.next_gear);
        let closed = self.closed();
        let tau = ((now - self.phase_start_s) / self.cfg.crossing_time_s).clamp(0.0, 1.0);
        // Torque handover: the oncoming clutch takes tau of the engine torque, the
        // off-going one is held just above the rest and is open when tau reaches 1.
        let engine_nm = i.engine_torque_nm.max(0.0);
        let per_n = self.cfg.clutch_torque_per_n_nm;
        out.clutch_force_cmd_n[s] =
            ((1.0 - tau) * engine_nm * self.cfg.crossing_hold_margin / per_n).min(closed);
        out.clutch_force_cmd_n[ns] = (tau * engine_nm / per_n).min(closed);
        if tau >= 1.0 {
            self.enter(ShiftPhase::Inertia, now);
        }
    }

    fn inertia(&mut self, i: &TcuInputs, now: f64, out: &mut TcuOutputs) {
        self.engage_next(out);
        let n = self.next_gear;
        let ns = shaft_of(n);
        out.clutch_force_cmd_n[ns] = self.closed();
        if self.upshift {
            out.torque_reduction_nm = self.cfg.inertia_torque_reduction_nm;
        }
        let slip = (i.engine_speed_rad_s - i.input_shaft_speed_rad_s[ns]).abs();
        let timed_out = now - self.phase_start_s > self.cfg.inertia_phase_timeout_s;
        if timed_out {
            self.faults |= faults::INERTIA_TIMEOUT;
        }
        if slip < self.cfg.lock_slip_rad_s || timed_out {
            // The oncoming clutch's engagement has ended: the shift is complete.
            self.gear = n;
            self.enter(ShiftPhase::Running, now);
            out.sync[1 - ns] = SyncCommand {
                target_gear: self.idle_shaft_gear(n),
                fork_force_n: self.cfg.fork_force_n,
            };
        }
    }

    /// Strategy (a), automatic mode: the next gear is pre-selected shortly before the upshift.
    fn early_preselect(&self, i: &TcuInputs, pedal: f64) -> Option<u8> {
        let g = self.gear;
        // No upshift from the top gear (and no schedule entry to read for it).
        if g >= self.cfg.top_gear || self.cfg.strategy != ShiftStrategy::PreselectBeforeShift {
            return None;
        }
        let auto = i.lever == DriverLever::Drive;
        let rpm = i.engine_speed_rad_s / RPM;
        let upshift = self.upshift_rpm(g, pedal);
        let ready = i.sync[shaft_of(g + 1)].engaged_gear == g + 1;
        let lead = self
            .cfg
            .preselect_lead_s
            .get(usize::from(g.saturating_sub(1)))
            .copied()
            .unwrap_or(0.0);
        let predicted = rpm + self.engine_accel_rpm_s.max(0.0) * lead;
        (auto
            && self.cfg.strategy == ShiftStrategy::PreselectBeforeShift
            && g < self.cfg.top_gear
            && !ready
            && predicted >= upshift
            && rpm < upshift)
            .then_some(g + 1)
    }

    /// What the shaft without the active gear holds while running.
    fn idle_shaft_gear(&self, active: u8) -> u8 {
        match self.cfg.strategy {
            ShiftStrategy::PreselectBeforeShift => 0,
            ShiftStrategy::PreselectAfterEngagement => {
                if active < self.cfg.top_gear {
                    active + 1
                } else {
                    active.saturating_sub(1)
                }
            }
        }
    }

    /// Lowest sensible gear at the present vehicle speed (starting from neutral while rolling).
    fn gear_for_speed(&self, i: &TcuInputs) -> u8 {
        let mut g = 1;
        while g < self.cfg.top_gear {
            let engine_rpm_in_g =
                i.output_speed_rad_s * self.cfg.gear_ratios[usize::from(g - 1)] / RPM;
            if engine_rpm_in_g > self.cfg.upshift_rpm_light_pedal[usize::from(g - 1)] {
                g += 1;
            } else {
                break;
            }
        }
        g
    }

    fn shift_request(
        &self,
        i: &TcuInputs,
        pedal: f64,
        paddle_up: bool,
        paddle_down: bool,
    ) -> Option<u8> {
        let g = self.gear;
        let rpm = i.engine_speed_rad_s / RPM;
        let rpm_in =
            |gear: u8| i.output_speed_rad_s * self.cfg.gear_ratios[usize::from(gear - 1)] / RPM;
        let room_below = |gear: u8| gear > 1 && rpm_in(gear - 1) < self.cfg.kickdown_max_rpm;
        match i.lever {
            DriverLever::Manual => {
                if paddle_up && g < self.cfg.top_gear {
                    Some(g + 1)
                } else if paddle_down && room_below(g) {
                    Some(g - 1)
                } else {
                    None
                }
            }
            _ => {
                let lugging = g > 1 && rpm < self.cfg.downshift_rpm[usize::from(g - 2)];
                // Kickdown: floored pedal, and the lower gear has room below its upshift speed.
                let kickdown = pedal >= self.cfg.kickdown_pedal
                    && room_below(g)
                    && rpm_in(g - 1) < self.upshift_rpm(g - 1, 1.0) * 0.95;
                if g < self.cfg.top_gear && rpm >= self.upshift_rpm(g, pedal) {
                    Some(g + 1)
                } else if lugging || kickdown {
                    Some(g - 1)
                } else {
                    None
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
