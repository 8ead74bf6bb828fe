//! Lockstep runs: plant and reference TCU on virtual time, tick by tick, as fast as the machine
//! allows. The TCU sees the plant's sensor values of the previous tick, as it would over a bus.

use crate::driver_trace::DriverTrace;
use crate::phase_tracker::PhaseTracker;
pub use crate::recording::{NoSeries, Recording, RigRecording, TickSink};
use crate::summary::{EnergySummary, RunSummary, WholeRunMeshes};
use dct_model::driveline::{EnergyLedger, CL1, CL2};
use dct_model::rattle::MeshStats;
use dct_model::{DriveLine, DriveLineInputs, DriveLineOutputs, Rig, SynchroCommand};
use dct_scenario::{Driver, DriverSample, PlantSpec, Scenario};
use dct_tcu::{SyncFeedback, Tcu, TcuConfig, TcuInputs, TcuOutputs};
use std::collections::BTreeMap;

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

/// Result of a lockstep run.
pub struct LockstepRun {
    pub summary: RunSummary,
    pub recording: Recording,
    /// A speed-trace driver's pedal and brake (rows only when recording).
    pub driver_trace: DriverTrace,
}

/// The first body speed that is not finite, as an error: a plant that diverged must end the
/// run, never give figures (or verdicts) computed from NaN.
pub fn check_finite(time_s: f64, speeds_rad_s: &[f64]) -> Result<(), String> {
    match speeds_rad_s.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!(
            "the plant diverged at t = {time_s:.6} s: body {} speed is {}",
            dct_model::driveline::BODY_NAMES
                .get(i)
                .copied()
                .unwrap_or("?"),
            speeds_rad_s[i]
        )),
    }
}

/// Progress callback: fraction done in 0..1.
pub type Progress<'a> = &'a mut dyn FnMut(f64);

/// Runs a driveline scenario in lockstep with the reference TCU; `record`: keep every tick
/// in memory (tests, short runs: about 850 B per tick; long runs stream with
/// [`run_driveline_into`] and a `crate::streaming::StreamingRecorder`).
pub fn run_driveline(
    scenario: &Scenario,
    record: bool,
    progress: Progress<'_>,
) -> Result<LockstepRun, String> {
    if !record {
        let (summary, driver_trace) = drive(scenario, &mut NoSeries, false, progress)?;
        return Ok(LockstepRun {
            summary,
            recording: Recording::default(),
            driver_trace,
        });
    }
    let mut recording = Recording::with_capacity(scenario.ticks() as usize);
    let (summary, driver_trace) = drive(scenario, &mut recording, true, progress)?;
    Ok(LockstepRun {
        summary,
        recording,
        driver_trace,
    })
}

/// Runs a driveline scenario in lockstep, handing every tick (and every `driver.csv` row) to
/// `sink` as it is produced: nothing of the run's length is held here.
pub fn run_driveline_into(
    scenario: &Scenario,
    sink: &mut dyn TickSink,
    progress: Progress<'_>,
) -> Result<RunSummary, String> {
    drive(scenario, sink, false, progress).map(|(summary, _)| summary)
}

/// The lockstep loop; `keep_driver_rows`: the driver trace keeps its rows in memory too.
fn drive(
    scenario: &Scenario,
    sink: &mut dyn TickSink,
    keep_driver_rows: bool,
    progress: Progress<'_>,
) -> Result<(RunSummary, DriverTrace), String> {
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
    let mut run = DrivelineLoop::new(
        scenario,
        DriveLine::new(params, initial),
        tcu,
        keep_driver_rows,
    );
    let dt = scenario.tick_s();
    let ticks = scenario.ticks();
    let report_every = (ticks / 200).max(1);
    let lost = |e: std::io::Error| format!("{}: writing the run's series: {e}", scenario.name);
    for k in 0..ticks {
        run.tick(k, k as f64 * dt, dt, sink, &lost)?;
        if k % report_every == 0 {
            progress(k as f64 / ticks as f64);
        }
    }
    let run = run.finish(scenario, ticks as f64 * dt, started);
    progress(1.0);
    Ok(run)
}

/// The state of a lockstep driveline run: the plant, the TCU, the driver and what watches them.
struct DrivelineLoop {
    plant: DriveLine,
    controller: Tcu,
    driver: Driver,
    driver_trace: DriverTrace,
    tracker: PhaseTracker,
    whole: WholeRunMeshes,
    start_energy: EnergyLedger,
}

impl DrivelineLoop {
    /// `keep_driver_rows`: the driver trace keeps its `driver.csv` rows in memory.
    fn new(
        scenario: &Scenario,
        plant: DriveLine,
        tcu: &TcuConfig,
        keep_driver_rows: bool,
    ) -> DrivelineLoop {
        let dt = scenario.tick_s();
        let tracker = PhaseTracker::new(
            scenario.rattle,
            scenario.quality,
            dt,
            plant.mesh_equivalent_masses_kg(),
        );
        let tolerance_km_h = scenario
            .driver
            .speed_trace
            .as_ref()
            .map_or(0.0, |s| s.tolerance_km_h);
        DrivelineLoop {
            start_energy: plant.outputs().energy,
            plant,
            controller: Tcu::new(tcu.clone()),
            driver: Driver::new(&scenario.driver),
            driver_trace: DriverTrace::new(dt, tolerance_km_h, keep_driver_rows),
            tracker,
            whole: WholeRunMeshes::default(),
        }
    }

    /// Tick `k` at time `t` (s): the driver and the TCU see the previous tick's plant outputs;
    /// the tick (and a due `driver.csv` row) goes to `sink`, whose errors `lost` words.
    fn tick(
        &mut self,
        k: u64,
        t: f64,
        dt: f64,
        sink: &mut dyn TickSink,
        lost: &dyn Fn(std::io::Error) -> String,
    ) -> Result<(), String> {
        let seen_m_s = self.plant.outputs().vehicle_speed_m_s;
        let d = self.driver.sample(t, seen_m_s);
        if let Some(row) = self.driver_trace.push(k, t, &d, seen_m_s * 3.6) {
            sink.driver_row(&row).map_err(lost)?;
        }
        let ti = tcu_inputs(self.plant.outputs(), &d);
        let cmd = *self.controller.step(&ti);
        let o = self.plant.step(&plant_inputs(&cmd, &d), dt);
        check_finite(o.time_s, &o.speed_rad_s)?;
        self.whole.add(o);
        self.tracker.tick(t, dt, &cmd, o);
        sink.tick(o, &cmd).map_err(lost)
    }

    /// The run's summary at its end time `end_s`.
    fn finish(
        mut self,
        scenario: &Scenario,
        end_s: f64,
        started: std::time::Instant,
    ) -> (RunSummary, DriverTrace) {
        let crate::phase_tracker::Tracked {
            phases,
            shifts,
            launches,
        } = self.tracker.finish(end_s);
        let final_out = self.plant.outputs();
        let summary = RunSummary {
            scenario: scenario.name.clone(),
            duration_s: end_s,
            wall_s: started.elapsed().as_secs_f64(),
            rate_hz: scenario.rate_hz,
            meshes: self.whole.summary(end_s),
            phases,
            shifts,
            launches,
            final_gear: self
                .controller
                .step(&tcu_inputs(final_out, &scenario.driver.sample(end_s)))
                .current_gear,
            final_vehicle_speed_km_h: final_out.vehicle_speed_m_s * 3.6,
            energy: EnergySummary::between(&self.start_energy, &final_out.energy),
            stats_window_s: None,
            driver: self.driver_trace.tracking(),
            modes: crate::summary::driveline_modes(&self.plant),
        };
        (summary, self.driver_trace)
    }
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
        check_finite(o.time_s, &[o.pinion_speed_rad_s, o.wheel_speed_rad_s])?;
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
        launches: vec![],
        final_gear: 1,
        final_vehicle_speed_km_h: 0.0,
        energy: crate::summary::EnergySummary::default(),
        stats_window_s: Some([params.stats_from_s, params.stats_to_s]),
        driver: None,
        modes: vec![],
    };
    progress(1.0);
    Ok((summary, rec))
}
