//! What a run records at full rate (or every N-th tick) for `series.csv` and the plots: one
//! column per signal. Lockstep runs fill it tick by tick; real-time runs fill it on the
//! writer thread.

use dct_model::driveline::{BODY_COUNT, MESH_COUNT};
use dct_model::DriveLineOutputs;
use dct_tcu::{ShiftPhase, TcuOutputs};

/// Everything a lockstep run recorded at full rate, for series files and plots.
#[derive(Debug, Default)]
pub struct Recording {
    pub t_s: Vec<f64>,
    pub speed_rad_s: Vec<[f64; BODY_COUNT]>,
    pub mesh_x_m: Vec<[f64; MESH_COUNT]>,
    pub mesh_force_n: Vec<[f64; MESH_COUNT]>,
    pub clutch_torque_nm: Vec<[f64; 2]>,
    pub clutch_slip_rad_s: Vec<[f64; 2]>,
    pub clutch_force_n: Vec<[f64; 2]>,
    pub fork_mm: Vec<[f64; 2]>,
    pub engaged_gear: Vec<[u8; 2]>,
    pub engine_torque_nm: Vec<f64>,
    pub output_torque_nm: Vec<f64>,
    /// The plant's longitudinal vehicle acceleration (m/s^2).
    pub vehicle_acceleration_m_s2: Vec<f64>,
    pub phase: Vec<ShiftPhase>,
    pub gear: Vec<u8>,
}

impl Recording {
    /// Room for `n` ticks.
    pub fn with_capacity(n: usize) -> Recording {
        Recording {
            t_s: Vec::with_capacity(n),
            speed_rad_s: Vec::with_capacity(n),
            mesh_x_m: Vec::with_capacity(n),
            mesh_force_n: Vec::with_capacity(n),
            clutch_torque_nm: Vec::with_capacity(n),
            clutch_slip_rad_s: Vec::with_capacity(n),
            clutch_force_n: Vec::with_capacity(n),
            fork_mm: Vec::with_capacity(n),
            engaged_gear: Vec::with_capacity(n),
            engine_torque_nm: Vec::with_capacity(n),
            output_torque_nm: Vec::with_capacity(n),
            vehicle_acceleration_m_s2: Vec::with_capacity(n),
            phase: Vec::with_capacity(n),
            gear: Vec::with_capacity(n),
        }
    }

    /// Appends one tick: the plant's outputs and the TCU's phase and gear.
    pub fn push(&mut self, o: &DriveLineOutputs, tcu: &TcuOutputs) {
        self.t_s.push(o.time_s);
        self.speed_rad_s.push(o.speed_rad_s);
        self.mesh_x_m.push(o.mesh.map(|m| m.x_m));
        self.mesh_force_n.push(o.mesh.map(|m| m.force_n));
        self.clutch_torque_nm.push(o.clutch.map(|c| c.torque_nm));
        self.clutch_slip_rad_s.push(o.clutch.map(|c| c.slip_rad_s));
        self.clutch_force_n.push(o.clutch.map(|c| c.clamp_force_n));
        self.fork_mm.push(o.synchro.map(|s| s.fork_position_mm));
        self.engaged_gear.push(o.synchro.map(|s| s.engaged_gear));
        self.engine_torque_nm.push(o.engine_torque_nm);
        self.output_torque_nm.push(o.output_torque_nm);
        self.vehicle_acceleration_m_s2
            .push(o.vehicle_acceleration_m_s2);
        self.phase.push(tcu.phase);
        self.gear.push(tcu.current_gear);
    }
}

/// Rig recording: time, pinion and wheel speed, x and force.
#[derive(Debug, Default)]
pub struct RigRecording {
    pub t_s: Vec<f64>,
    pub pinion_speed_rad_s: Vec<f64>,
    pub wheel_speed_rad_s: Vec<f64>,
    pub x_m: Vec<f64>,
    pub force_n: Vec<f64>,
}
