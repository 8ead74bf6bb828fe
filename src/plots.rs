//! The run's PNG plots, from a lockstep recording: the paper's Figs. 3, 9-12, the rattle map
//! of Figs. 4-7 and the wavelet scalograms of Figs. 13-15.

use crate::lockstep::{LockstepRun, Recording, RigRecording};
use crate::summary::RunSummary;
use dct_model::driveline::{pinion, BODY_COUNT, CL1, CL2, F, MESH_NAMES};
use dct_model::rattle::MeshCondition;
use dct_model::RigParams;
use dct_report::plots::{self, MeshState, Overlay, TimeWindow};
use dct_report::wavelet;
use dct_scenario::{PlantSpec, Scenario};
use std::f64::consts::PI;
use std::path::Path;

const RAD_S_TO_RPM: f64 = 30.0 / PI;

fn column(rows: &[[f64; BODY_COUNT]], i: usize, scale: f64) -> Vec<f64> {
    rows.iter().map(|r| r[i] * scale).collect()
}

/// Mesh frequency over time of gear `g` (1..6): pinion speed × pinion teeth.
pub fn mesh_frequency_hz(run: &LockstepRun, g: usize, teeth: u32, every: usize) -> Vec<(f64, f64)> {
    let r = &run.recording;
    (0..r.t_s.len())
        .step_by(every.max(1))
        .map(|k| {
            (
                r.t_s[k],
                r.speed_rad_s[k][pinion(g)].abs() / (2.0 * PI) * f64::from(teeth),
            )
        })
        .collect()
}

/// The time plots of a run from its recording (full rate or decimated): speeds (paper Figs.
/// 9-10), relative motion of the six pairs (Figs. 11-12) and the rattle map (Figs. 4-7).
pub fn time_plots(
    dir: &Path,
    scenario: &Scenario,
    s: &RunSummary,
    r: &Recording,
) -> anyhow::Result<()> {
    let PlantSpec::DriveLine { params, .. } = &scenario.plant else {
        anyhow::bail!("not a driveline scenario");
    };
    let shift_labels: Vec<String> = s
        .shifts
        .iter()
        .map(|sh| format!("{}-{}", sh.from, sh.to))
        .collect();
    let windows: Vec<TimeWindow> = s
        .shifts
        .iter()
        .zip(&shift_labels)
        .filter(|(sh, _)| sh.t_end_s > sh.t_start_s)
        .map(|(sh, l)| (sh.t_start_s, sh.t_end_s, l.as_str()))
        .collect();
    let f = column(&r.speed_rad_s, F, RAD_S_TO_RPM);
    let c1 = column(&r.speed_rad_s, CL1, RAD_S_TO_RPM);
    let c2 = column(&r.speed_rad_s, CL2, RAD_S_TO_RPM);
    // The shift quality's source signal under the same shift windows, in a panel of its own
    // (the speed plot's scale in rpm would flatten it).
    plots::speeds_and_panel_png(
        &dir.join("speeds.png"),
        &format!(
            "{}: flywheel and clutch speeds (paper Figs. 9-10)",
            s.scenario
        ),
        &r.t_s,
        &[
            ("flywheel", &f),
            ("clutch 1 (odd shaft)", &c1),
            ("clutch 2 (even shaft)", &c2),
        ],
        "speed [rpm]",
        (
            "vehicle acceleration",
            &[("vehicle", &r.vehicle_acceleration_m_s2)],
            "acceleration [m/s^2]",
        ),
        &windows,
    )?;
    let xs: Vec<Vec<f64>> = (0..6)
        .map(|m| r.mesh_x_m.iter().map(|x| x[m]).collect())
        .collect();
    let pairs: Vec<(&str, &[f64])> = (0..6).map(|m| (MESH_NAMES[m], xs[m].as_slice())).collect();
    plots::relative_motion_png(
        &dir.join("relative_motion.png"),
        &format!(
            "{}: relative motion of the six pairs, +/-b band (paper Figs. 11-12)",
            s.scenario
        ),
        &r.t_s,
        &pairs,
        params.mesh.half_backlash_m,
        &windows,
    )?;
    let phase_windows: Vec<TimeWindow> = s
        .phases
        .iter()
        .filter(|p| p.t1_s > p.t0_s)
        .map(|p| (p.t0_s, p.t1_s, p.name.as_str()))
        .collect();
    if !phase_windows.is_empty() {
        let states: Vec<Vec<MeshState>> = MESH_NAMES
            .iter()
            .map(|m| {
                s.phases
                    .iter()
                    .filter(|p| p.t1_s > p.t0_s)
                    .map(|p| match p.condition(m) {
                        Some(MeshCondition::Loaded) => MeshState::Loaded,
                        Some(MeshCondition::Rattling) => MeshState::Rattling,
                        _ => MeshState::Quiet,
                    })
                    .collect()
            })
            .collect();
        plots::rattle_map_png(
            &dir.join("rattle_map.png"),
            &format!("{}: rattle map (paper Figs. 4-7)", s.scenario),
            &MESH_NAMES,
            &phase_windows,
            &states,
        )?;
    }
    Ok(())
}

pub fn driveline_plots(dir: &Path, scenario: &Scenario, run: &LockstepRun) -> anyhow::Result<()> {
    let PlantSpec::DriveLine { params, .. } = &scenario.plant else {
        anyhow::bail!("not a driveline scenario");
    };
    time_plots(dir, scenario, &run.summary, &run.recording)?;
    let (r, s) = (&run.recording, &run.summary);
    let xs: Vec<Vec<f64>> = (0..6)
        .map(|m| r.mesh_x_m.iter().map(|x| x[m]).collect())
        .collect();
    let fs = scenario.rate_hz;
    let freqs = wavelet::log_spaced_hz(20.0, (fs / 2.0 * 0.6).min(3000.0), 72);
    for g in [2usize, 3, 4] {
        let x_um: Vec<f64> = xs[g - 1].iter().map(|x| x * 1e6).collect();
        let opts = wavelet::MorletOptions {
            omega0: 6.0,
            output_rate_hz: Some(200.0),
            t_start_s: r.t_s.first().copied().unwrap_or(0.0),
        };
        let sc = wavelet::morlet_scalogram_with(&x_um, fs, &freqs, &opts)?;
        let teeth = params.gears[g - 1].pinion_teeth;
        let line = mesh_frequency_hz(run, g, teeth, (fs / 100.0) as usize);
        let label = format!("mesh frequency (shaft speed x {teeth} teeth)");
        plots::scalogram_png(
            &dir.join(format!("scalogram_g{g}.png")),
            &format!(
                "{}: Morlet scalogram of gear {g} relative motion (paper Figs. 13-15)",
                s.scenario
            ),
            &sc,
            "um",
            &[Overlay {
                label: &label,
                points: &line,
            }],
        )?;
    }
    Ok(())
}

pub fn rig_plots(dir: &Path, params: &RigParams, r: &RigRecording) -> anyhow::Result<()> {
    let window = [(
        params.stats_from_s,
        params.stats_to_s.min(r.t_s.last().copied().unwrap_or(0.0)),
        "statistics window",
    )];
    let windows: Vec<TimeWindow> = window.iter().filter(|w| w.1 > w.0).copied().collect();
    plots::relative_motion_png(
        &dir.join("relative_motion.png"),
        "Rig (paper Fig. 3): relative motion of the 1st-gear pair, +/-b band",
        &r.t_s,
        &[("g1", &r.x_m)],
        params.mesh.half_backlash_m,
        &windows,
    )?;
    let wp: Vec<f64> = r
        .pinion_speed_rad_s
        .iter()
        .map(|w| w * RAD_S_TO_RPM)
        .collect();
    let ratio = params.wheel_pitch_radius_m / params.pinion_pitch_radius_m;
    let ww: Vec<f64> = r
        .wheel_speed_rad_s
        .iter()
        .map(|w| w * RAD_S_TO_RPM * ratio)
        .collect();
    plots::speeds_png(
        &dir.join("speeds.png"),
        "Rig: pinion speed and wheel speed referred to the pinion",
        &r.t_s,
        &[("pinion", &wp), ("wheel x ratio", &ww)],
        "speed [rpm]",
        &windows,
    )?;
    Ok(())
}
