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

/// One tick of a driveline run as `series.csv` writes it: what [`Recording`] keeps per tick.
#[derive(Debug, Clone, Copy)]
pub struct SeriesRow {
    pub t_s: f64,
    pub speed_rad_s: [f64; BODY_COUNT],
    pub mesh_x_m: [f64; MESH_COUNT],
    pub mesh_force_n: [f64; MESH_COUNT],
    pub clutch_torque_nm: [f64; 2],
    pub clutch_slip_rad_s: [f64; 2],
    pub clutch_force_n: [f64; 2],
    pub fork_mm: [f64; 2],
    pub engaged_gear: [u8; 2],
    pub engine_torque_nm: f64,
    pub output_torque_nm: f64,
    pub vehicle_acceleration_m_s2: f64,
    pub phase: ShiftPhase,
    pub gear: u8,
}

impl SeriesRow {
    /// The plant's outputs and the TCU's phase and gear of one tick.
    pub fn of(o: &DriveLineOutputs, tcu: &TcuOutputs) -> SeriesRow {
        SeriesRow {
            t_s: o.time_s,
            speed_rad_s: o.speed_rad_s,
            mesh_x_m: o.mesh.map(|m| m.x_m),
            mesh_force_n: o.mesh.map(|m| m.force_n),
            clutch_torque_nm: o.clutch.map(|c| c.torque_nm),
            clutch_slip_rad_s: o.clutch.map(|c| c.slip_rad_s),
            clutch_force_n: o.clutch.map(|c| c.clamp_force_n),
            fork_mm: o.synchro.map(|s| s.fork_position_mm),
            engaged_gear: o.synchro.map(|s| s.engaged_gear),
            engine_torque_nm: o.engine_torque_nm,
            output_torque_nm: o.output_torque_nm,
            vehicle_acceleration_m_s2: o.vehicle_acceleration_m_s2,
            phase: tcu.phase,
            gear: tcu.current_gear,
        }
    }
}

/// Where a lockstep run puts what it records, tick by tick: in memory ([`Recording`]),
/// nowhere ([`NoSeries`]) or streamed to the run directory (`crate::streaming`).
pub trait TickSink {
    /// One tick's plant outputs and TCU outputs.
    fn tick(&mut self, o: &DriveLineOutputs, tcu: &TcuOutputs) -> std::io::Result<()>;
    /// One `driver.csv` row of a speed-trace driver (10 per simulated second).
    fn driver_row(&mut self, _row: &crate::driver_trace::DriverRow) -> std::io::Result<()> {
        Ok(())
    }
}

/// Records nothing: campaign cases, benchmarks.
pub struct NoSeries;

impl TickSink for NoSeries {
    fn tick(&mut self, _o: &DriveLineOutputs, _tcu: &TcuOutputs) -> std::io::Result<()> {
        Ok(())
    }
}

impl TickSink for Recording {
    fn tick(&mut self, o: &DriveLineOutputs, tcu: &TcuOutputs) -> std::io::Result<()> {
        self.push(o, tcu);
        Ok(())
    }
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
        self.push_row(&SeriesRow::of(o, tcu));
    }

    /// Appends one tick's row.
    pub fn push_row(&mut self, r: &SeriesRow) {
        self.t_s.push(r.t_s);
        self.speed_rad_s.push(r.speed_rad_s);
        self.mesh_x_m.push(r.mesh_x_m);
        self.mesh_force_n.push(r.mesh_force_n);
        self.clutch_torque_nm.push(r.clutch_torque_nm);
        self.clutch_slip_rad_s.push(r.clutch_slip_rad_s);
        self.clutch_force_n.push(r.clutch_force_n);
        self.fork_mm.push(r.fork_mm);
        self.engaged_gear.push(r.engaged_gear);
        self.engine_torque_nm.push(r.engine_torque_nm);
        self.output_torque_nm.push(r.output_torque_nm);
        self.vehicle_acceleration_m_s2
            .push(r.vehicle_acceleration_m_s2);
        self.phase.push(r.phase);
        self.gear.push(r.gear);
    }

    /// Ticks recorded.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Tick `k`'s row (`k < len()`).
    pub fn row(&self, k: usize) -> SeriesRow {
        SeriesRow {
            t_s: self.t_s[k],
            speed_rad_s: self.speed_rad_s[k],
            mesh_x_m: self.mesh_x_m[k],
            mesh_force_n: self.mesh_force_n[k],
            clutch_torque_nm: self.clutch_torque_nm[k],
            clutch_slip_rad_s: self.clutch_slip_rad_s[k],
            clutch_force_n: self.clutch_force_n[k],
            fork_mm: self.fork_mm[k],
            engaged_gear: self.engaged_gear[k],
            engine_torque_nm: self.engine_torque_nm[k],
            output_torque_nm: self.output_torque_nm[k],
            vehicle_acceleration_m_s2: self.vehicle_acceleration_m_s2[k],
            phase: self.phase[k],
            gear: self.gear[k],
        }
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
