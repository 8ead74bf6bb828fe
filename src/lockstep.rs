//! Lockstep runs: plant and reference TCU on virtual time, tick by tick, as fast as the machine
//! allows. The TCU sees the plant's sensor values of the previous tick, as it would over a bus.

use crate::summary::{PhaseRecord, RunSummary, ShiftRecord};
use dct_model::driveline::{BODY_COUNT, CL1, CL2, MESH_COUNT, MESH_NAMES};
use dct_model::rattle::{MeshStats, RattleThresholds};
use dct_model::{DriveLine, DriveLineInputs, DriveLineOutputs, Rig, SynchroCommand};
use dct_scenario::{DriverProfile, DriverSample, PlantSpec, Scenario};
use dct_tcu::controller::shaft_of;
use dct_tcu::{ShiftPhase, SyncFeedback, Tcu, TcuInputs, TcuOutputs};
use std::collections::BTreeMap;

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
    pub phase: Vec<ShiftPhase>,
    pub gear: Vec<u8>,
}

impl Recording {
    fn with_capacity(n: usize) -> Recording {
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
        self.phase.push(tcu.phase);
        self.gear.push(tcu.current_gear);
    }
}

/// Maps the plant's outputs and the driver to what the TCU reads.
pub fn tcu_inputs(o: &DriveLineOutputs, d: &DriverSample) -> TcuInputs {
    TcuInputs {
        time_s: o.time_s,
        engine_speed_rad_s: o.speed_rad_s[dct_model::driveline::F],
        engine_torque_nm: o.engine_mean_torque_nm,
        pedal: d.pedal,
        brake: d.brake,
        input_shaft_speed_rad_s: [o.speed_rad_s[CL1], o.speed_rad_s[CL2]],
        output_speed_rad_s: o.speed_rad_s[dct_model::driveline::D],
        vehicle_speed_m_s: o.vehicle_speed_m_s,
        clutch_force_n: o.clutch.map(|c| c.clamp_force_n),
        sync: o.synchro.map(|s| SyncFeedback {
            engaged_gear: s.engaged_gear,
            synchronising: s.state == dct_model::synchro::SyncState::Synchronising,
        }),
        lever: d.lever,
        paddle_up: d.paddle_up,
        paddle_down: d.paddle_down,
    }
}

/// Maps the TCU's commands and the driver to the plant's inputs.
pub fn plant_inputs(t: &TcuOutputs, d: &DriverSample) -> DriveLineInputs {
    DriveLineInputs {
        clutch_force_cmd_n: t.clutch_force_cmd_n,
        synchro: t.sync.map(|s| SynchroCommand {
            target_gear: s.target_gear,
            fork_force_n: s.fork_force_n,
        }),
        pedal: d.pedal,
        brake: d.brake,
        torque_reduction_nm: t.torque_reduction_nm,
    }
}

/// Cuts a run into phases of constant (TCU phase, gear, target gear, target's dog engaged) and
/// keeps per-phase mesh statistics; also tracks shifts. The TCU's pre-selection is cut in two on
/// the plant's synchroniser feedback: "synchronising N" while the fork travels and the cone
/// slips (N's dog not engaged), "preselect N" once N is engaged and the TCU waits for the
/// crossing (the paper's Fig. 5 "2nd gear pre-selected"). The cut uses the feedback of the
/// previous tick, the one the lockstep TCU decided on, so a crossing that starts as soon as
/// the dog engages leaves no one-tick "preselect" behind.
pub struct PhaseTracker {
    current: Option<(PhaseKey, f64)>,
    /// Gear engaged on each shaft at the previous tick (None before the first).
    engaged_before: Option<[u8; 2]>,
    stats: [MeshStats; MESH_COUNT],
    phases: Vec<PhaseRecord>,
    shifts: Vec<ShiftRecord>,
    open_shift: Option<OpenShift>,
    thresholds: RattleThresholds,
    /// Trend of each input shaft's speed: oscillation is the deviation from it.
    trend: [f64; 2],
    /// Output torque through the same 20 ms filter: the torque interruption's reference.
    output_trend_nm: f64,
    trend_tau_s: f64,
    window_ticks: u64,
    equivalent_mass_kg: [f64; MESH_COUNT],
}

/// A shift under way: what its record will say.
#[derive(Debug, Clone, Copy)]
struct OpenShift {
    from: u8,
    to: u8,
    t_start_s: f64,
    osc_sum: f64,
    osc_n: u64,
    output_before_nm: f64,
    output_min_nm: f64,
    slip_energy_j: f64,
    tie_up_nm: f64,
}

impl OpenShift {
    /// The shift's record, ended at `t` (`completed` false: the run ended first).
    fn record(&self, t: f64, completed: bool) -> ShiftRecord {
        let rms = if self.osc_n > 0 {
            (self.osc_sum / self.osc_n as f64).sqrt()
        } else {
            0.0
        };
        let interruption = if self.output_before_nm > 1.0 {
            (1.0 - self.output_min_nm / self.output_before_nm).max(0.0)
        } else {
            0.0
        };
        ShiftRecord {
            from: self.from,
            to: self.to,
            t_start_s: self.t_start_s,
            t_end_s: t,
            duration_s: t - self.t_start_s,
            completed,
            speed_oscillation_rms_rad_s: rms,
            output_torque_before_nm: self.output_before_nm,
            output_torque_min_nm: self.output_min_nm,
            torque_interruption: interruption,
            clutch_slip_energy_j: self.slip_energy_j,
            tie_up_nm: self.tie_up_nm,
        }
    }
}

/// (TCU phase, gear, target gear, synchronising): what a phase is made of.
type PhaseKey = (ShiftPhase, u8, u8, bool);

/// Kind of the pre-selection part before the target gear's dog engages.
pub const SYNCHRONISING: &str = "synchronising";

fn phase_kind(phase: ShiftPhase, synchronising: bool) -> &'static str {
    if phase == ShiftPhase::Preselect && synchronising {
        SYNCHRONISING
    } else {
        phase.name()
    }
}

fn phase_name(phase: ShiftPhase, gear: u8, target: u8, synchronising: bool) -> String {
    match phase {
        ShiftPhase::Preselect if synchronising => format!("{SYNCHRONISING} {target}"),
        ShiftPhase::Preselect => format!("preselect {target}"),
        ShiftPhase::Crossing | ShiftPhase::Inertia => format!("{} {gear}-{target}", phase.name()),
        _ => format!("{} {gear}", phase.name()),
    }
}

/// Torque with which the two clutches fight each other: one drives the shaft while the other
/// brakes it (N m, 0 when they do not).
fn tie_up_nm(t1: f64, t2: f64) -> f64 {
    if t1 < 0.0 && t2 > 0.0 {
        (-t1).min(t2)
    } else if t2 < 0.0 && t1 > 0.0 {
        (-t2).min(t1)
    } else {
        0.0
    }
}

impl PhaseTracker {
    /// `equivalent_mass_kg`: each pair's equivalent mass, for the rattle index (impact
    /// power) of each phase: without it every phase's `rattle_index_w` would be 0.
    pub fn new(
        thresholds: RattleThresholds,
        speeds: [f64; 2],
        dt_s: f64,
        equivalent_mass_kg: [f64; MESH_COUNT],
    ) -> PhaseTracker {
        let window_ticks = ((thresholds.rattle_window_s / dt_s).round() as u64).max(1);
        PhaseTracker {
            window_ticks,
            current: None,
            engaged_before: None,
            stats: [MeshStats::with_window(window_ticks); MESH_COUNT],
            phases: Vec::new(),
            shifts: Vec::new(),
            open_shift: None,
            thresholds,
            trend: speeds,
            output_trend_nm: 0.0,
            trend_tau_s: 0.02,
            equivalent_mass_kg,
        }
    }

    /// Closes the last phase at `t_end_s` and gives the phases and shifts.
    pub fn finish(mut self, t_end_s: f64) -> (Vec<PhaseRecord>, Vec<ShiftRecord>) {
        self.close_phase(t_end_s);
        // A shift still under way when the run ended started all the same: kept, marked.
        if let Some(sh) = self.open_shift.take() {
            self.shifts.push(sh.record(t_end_s, false));
        }
        (self.phases, self.shifts)
    }

    pub fn close_phase(&mut self, t1: f64) {
        if let Some(((phase, gear, target, synchronising), t0)) = self.current.take() {
            let mut rec = PhaseRecord::new(
                phase_name(phase, gear, target, synchronising),
                phase_kind(phase, synchronising),
                gear,
                target,
                t0,
                t1,
            );
            for (i, s) in self.stats.iter().enumerate() {
                let summary = s.summary(t1 - t0);
                rec.add_mesh(
                    MESH_NAMES[i],
                    &summary,
                    &self.thresholds,
                    self.equivalent_mass_kg[i],
                );
            }
            self.phases.push(rec);
        }
        self.stats = [MeshStats::with_window(self.window_ticks); MESH_COUNT];
    }

    pub fn tick(&mut self, t: f64, dt: f64, tcu: &TcuOutputs, o: &DriveLineOutputs) {
        let target = tcu.target_gear;
        let engaged_now = o.synchro.map(|s| s.engaged_gear);
        let engaged = self.engaged_before.unwrap_or(engaged_now);
        self.engaged_before = Some(engaged_now);
        let synchronising = tcu.phase == ShiftPhase::Preselect
            && (1..=6).contains(&target)
            && engaged[shaft_of(target)] != target;
        let key = (tcu.phase, tcu.current_gear, target, synchronising);
        let changed = match self.current {
            Some((k, _)) => k != key,
            None => true,
        };
        if changed {
            self.close_phase(t);
            self.current = Some((key, t));
        }
        for (i, s) in self.stats.iter_mut().enumerate() {
            s.add(&o.mesh[i]);
        }
        // Shaft-speed oscillation: deviation of both input shafts from their 20 ms trend.
        let a = (dt / self.trend_tau_s).min(1.0);
        let speeds = [o.speed_rad_s[CL1], o.speed_rad_s[CL2]];
        let mut dev2 = 0.0;
        for (trend, speed) in self.trend.iter_mut().zip(speeds) {
            *trend += a * (speed - *trend);
            let d = speed - *trend;
            dev2 += d * d;
        }
        self.output_trend_nm += a * (o.output_torque_nm - self.output_trend_nm);
        let shifting = matches!(
            tcu.phase,
            ShiftPhase::Preselect | ShiftPhase::Crossing | ShiftPhase::Inertia
        );
        match (shifting, self.open_shift) {
            (true, None) => {
                self.open_shift = Some(OpenShift {
                    from: tcu.current_gear,
                    to: tcu.target_gear,
                    t_start_s: t,
                    osc_sum: 0.0,
                    osc_n: 0,
                    output_before_nm: self.output_trend_nm,
                    output_min_nm: self.output_trend_nm,
                    slip_energy_j: 0.0,
                    tie_up_nm: 0.0,
                });
            }
            (false, Some(sh)) => {
                self.shifts.push(sh.record(t, true));
                self.open_shift = None;
            }
            _ => {}
        }
        if let Some(sh) = self.open_shift.as_mut() {
            sh.osc_sum += dev2 / 2.0;
            sh.osc_n += 1;
            sh.output_min_nm = sh.output_min_nm.min(self.output_trend_nm);
            sh.slip_energy_j += o.clutch[0].slip_energy_j + o.clutch[1].slip_energy_j;
            sh.tie_up_nm = sh
                .tie_up_nm
                .max(tie_up_nm(o.clutch[0].torque_nm, o.clutch[1].torque_nm));
        }
    }
}

/// Result of a lockstep run.
pub struct LockstepRun {
    pub summary: RunSummary,
    pub recording: Recording,
}

/// Progress callback: fraction done in 0..1.
pub type Progress<'a> = &'a mut dyn FnMut(f64);

/// Runs a driveline scenario in lockstep with the reference TCU.
pub fn run_driveline(
    scenario: &Scenario,
    record: bool,
    progress: Progress<'_>,
) -> Result<LockstepRun, String> {
    let PlantSpec::DriveLine {
        params,
        initial,
        tcu,
        ..
    } = &scenario.plant
    else {
        return Err(format!("{}: not a driveline scenario", scenario.name));
    };
    let started = std::time::Instant::now();
    let mut plant = DriveLine::new(params, initial);
    let mut controller = Tcu::new((**tcu).clone());
    let dt = scenario.tick_s();
    let ticks = scenario.ticks();
    let mut rec = if record {
        Recording::with_capacity(ticks as usize)
    } else {
        Recording::default()
    };
    let mut tracker = PhaseTracker::new(
        scenario.rattle,
        [
            plant.outputs().speed_rad_s[CL1],
            plant.outputs().speed_rad_s[CL2],
        ],
        dt,
        std::array::from_fn(|i| plant.mesh(i).equivalent_mass_kg),
    );
    let mut whole = [MeshStats::default(); MESH_COUNT];
    let driver: &DriverProfile = &scenario.driver;
    let start_energy = plant.outputs().energy;
    let report_every = (ticks / 200).max(1);
    for k in 0..ticks {
        let t = k as f64 * dt;
        let d = driver.sample(t);
        let ti = tcu_inputs(plant.outputs(), &d);
        let cmd = *controller.step(&ti);
        let o = plant.step(&plant_inputs(&cmd, &d), dt);
        for (i, s) in whole.iter_mut().enumerate() {
            s.add(&o.mesh[i]);
        }
        tracker.tick(t, dt, &cmd, o);
        if record {
            rec.push(o, &cmd);
        }
        if k % report_every == 0 {
            progress(k as f64 / ticks as f64);
        }
    }
    let end = ticks as f64 * dt;
    let (phases, shifts) = tracker.finish(end);
    let final_out = plant.outputs();
    let mut meshes = BTreeMap::new();
    for (i, s) in whole.iter().enumerate() {
        meshes.insert(MESH_NAMES[i].to_string(), s.summary(end));
    }
    let e = final_out.energy;
    let summary = RunSummary {
        scenario: scenario.name.clone(),
        duration_s: end,
        wall_s: started.elapsed().as_secs_f64(),
        rate_hz: scenario.rate_hz,
        meshes,
        phases,
        shifts,
        final_gear: controller
            .step(&tcu_inputs(final_out, &driver.sample(end)))
            .current_gear,
        final_vehicle_speed_km_h: final_out.vehicle_speed_m_s * 3.6,
        energy: crate::summary::EnergySummary::between(&start_energy, &e),
        stats_window_s: None,
    };
    progress(1.0);
    Ok(LockstepRun {
        summary,
        recording: rec,
    })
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

/// Runs the single-pair rig; statistics cover the rig's configured window.
pub fn run_rig(
    scenario: &Scenario,
    progress: Progress<'_>,
) -> Result<(RunSummary, RigRecording), String> {
    let PlantSpec::Rig { params } = &scenario.plant else {
        return Err(format!("{}: not a rig scenario", scenario.name));
    };
    let started = std::time::Instant::now();
    let mut rig = Rig::new(params);
    let dt = scenario.tick_s();
    let ticks = scenario.ticks();
    let mut rec = RigRecording::default();
    let mut stats = MeshStats::default();
    let report_every = (ticks / 200).max(1);
    for k in 0..ticks {
        let o = rig.step(dt);
        if o.time_s > params.stats_from_s && o.time_s <= params.stats_to_s + 1e-12 {
            stats.add(&o.mesh);
        }
        rec.t_s.push(o.time_s);
        rec.pinion_speed_rad_s.push(o.pinion_speed_rad_s);
        rec.wheel_speed_rad_s.push(o.wheel_speed_rad_s);
        rec.x_m.push(o.mesh.x_m);
        rec.force_n.push(o.mesh.force_n);
        if k % report_every == 0 {
            progress(k as f64 / ticks as f64);
        }
    }
    let window = (params.stats_to_s.min(ticks as f64 * dt) - params.stats_from_s).max(0.0);
    let mut meshes = BTreeMap::new();
    meshes.insert("g1".to_string(), stats.summary(window));
    let summary = RunSummary {
        scenario: scenario.name.clone(),
        duration_s: ticks as f64 * dt,
        wall_s: started.elapsed().as_secs_f64(),
        rate_hz: scenario.rate_hz,
        meshes,
        phases: vec![],
        shifts: vec![],
        final_gear: 1,
        final_vehicle_speed_km_h: 0.0,
        energy: crate::summary::EnergySummary::default(),
        stats_window_s: Some([params.stats_from_s, params.stats_to_s]),
    };
    progress(1.0);
    Ok((summary, rec))
}
