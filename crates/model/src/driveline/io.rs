//! What the plant takes in and gives out each tick.

use super::layout::{BODY_COUNT, MESH_COUNT};
use crate::rattle::MeshTick;
use crate::synchro::SyncState;

/// Command to one shaft's synchroniser.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SynchroCommand {
    /// Gear to engage on this shaft (0: neutral).
    pub target_gear: u8,
    pub fork_force_n: f64,
}

/// Everything the plant takes in each tick: the TCU's actuator commands and the driver.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveLineInputs {
    /// Clamp-force targets of clutch 1 and 2 (N).
    pub clutch_force_cmd_n: [f64; 2],
    /// Odd shaft, even shaft.
    pub synchro: [SynchroCommand; 2],
    /// Accelerator pedal, 0..1.
    pub pedal: f64,
    /// Brake pedal, 0..1.
    pub brake: f64,
    /// Engine torque reduction requested by the TCU (N m, ≥ 0).
    pub torque_reduction_nm: f64,
}

/// One clutch over one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClutchTick {
    /// Torque from flywheel to hub at the end of the tick (N m).
    pub torque_nm: f64,
    /// Flywheel minus hub speed (rad/s).
    pub slip_rad_s: f64,
    pub clamp_force_n: f64,
    pub stuck: bool,
    /// Energy turned to heat in this tick (J).
    pub slip_energy_j: f64,
}

/// One shaft's synchroniser at the end of a tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct SynchroTick {
    pub state: SyncState,
    pub gear: u8,
    pub engaged_gear: u8,
    pub fork_position_mm: f64,
    pub cone_torque_nm: f64,
    pub command_rejected: bool,
}

/// Cumulative energy bookkeeping (J) since the start of the run.
#[derive(Debug, Clone, Copy, Default)]
pub struct EnergyLedger {
    /// Work of engine, road load and brake on the driveline.
    pub work_in_j: f64,
    /// Heat: dampers, contact damping, squeeze film, drag, clutch and cone slip, dog release.
    pub dissipated_j: f64,
    pub kinetic_j: f64,
    pub elastic_j: f64,
    /// Work of the conservative elements (shaft springs, tooth contact springs, dog springs) on
    /// the bodies; `conservative_work_j + Δelastic_j` is the integrator's energy error.
    pub conservative_work_j: f64,
}

/// What the plant gives out each tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct DriveLineOutputs {
    pub time_s: f64,
    pub speed_rad_s: [f64; BODY_COUNT],
    pub mesh: [MeshTick; MESH_COUNT],
    pub clutch: [ClutchTick; 2],
    pub synchro: [SynchroTick; 2],
    /// Instantaneous crank torque at the end of the tick (N m).
    pub engine_torque_nm: f64,
    /// Mean brake torque the engine ECU would report (N m).
    pub engine_mean_torque_nm: f64,
    pub engine_load: f64,
    /// Torque of both final-drive meshes on D (N m): the gearbox output torque.
    pub output_torque_nm: f64,
    pub road_load_nm: f64,
    pub vehicle_speed_m_s: f64,
    /// Mean longitudinal acceleration over the tick (m/s²), from the vehicle body's speed.
    pub vehicle_acceleration_m_s2: f64,
    pub oil_temperature_c: f64,
    pub energy: EnergyLedger,
}

/// Which external torques act (free-vibration checks switch them off).
#[derive(Debug, Clone, Copy)]
pub struct Excitation {
    pub engine: bool,
    pub road_load: bool,
}

impl Default for Excitation {
    fn default() -> Self {
        Excitation {
            engine: true,
            road_load: true,
        }
    }
}
