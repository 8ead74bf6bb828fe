//! The run's PNG plots: the paper's Figs. 3, 9-12, the rattle map of Figs. 4-7 and the
//! wavelet scalograms of Figs. 13-15. A driveline run's plots come from bounded data: the
//! time plots from the plotted signals' min/max envelope (`crate::plot_envelope`), the
//! scalograms from a streaming transform onto at most `SCALOGRAM_COLUMNS` columns.

use crate::plot_envelope::{Envelope, PLOT_POINTS};
use crate::recording::{Recording, RigRecording, SeriesRow};
use crate::summary::RunSummary;
use dct_model::driveline::{pinion, CL1, CL2, F, MESH_NAMES};
use dct_model::rattle::MeshCondition;
use dct_model::RigParams;
use dct_report::plots::{self, MeshState, Overlay, TimeWindow};
use dct_report::wavelet::{self, Scalogram, StreamingScalogram};
use dct_scenario::{PlantSpec, Scenario};
use std::f64::consts::PI;
use std::path::Path;

const RAD_S_TO_RPM: f64 = 30.0 / PI;

/// Gears whose relative motion gets a scalogram (paper Figs. 13-15).
pub const SCALOGRAM_GEARS: [usize; 3] = [2, 3, 4];
/// Scalogram analysis frequencies: log-spaced from 20 Hz to 3 kHz (at most 0.3 fs).
const SCALOGRAM_FREQS: usize = 72;
/// Scalogram time columns: the paper's 5 ms (200 Hz) up to 10 s of run, then this many over
/// the run (an 1800 s drive cycle: 0.9 s per column, each the maximum over its ticks).
pub const SCALOGRAM_COLUMNS: usize = 2000;
const SCALOGRAM_COLUMN_RATE_HZ: f64 = 200.0;

/// The signals of the time plots, in the order of [`PlotEnvelope`]: flywheel, clutch 1,
/// clutch 2 speeds (rad/s), vehicle acceleration, the six gear pairs' x (m), the pinion
/// speeds of the scalogram gears (the mesh-frequency line).
pub const PLOTTED: usize = 13;
const ACCELERATION: usize = 3;
const MESH_X: usize = 4;
const PINION: usize = 10;

/// The time plots' data reduced as the ticks come (bounded: `crate::plot_envelope`).
pub type PlotEnvelope = Envelope<PLOTTED>;

/// The plotted signals of one tick.
pub fn plotted(r: &SeriesRow) -> [f64; PLOTTED] {
    let mut v = [0.0; PLOTTED];
    v[..3].copy_from_slice(&[r.speed_rad_s[F], r.speed_rad_s[CL1], r.speed_rad_s[CL2]]);
    v[ACCELERATION] = r.vehicle_acceleration_m_s2;
    v[MESH_X..MESH_X + 6].copy_from_slice(&r.mesh_x_m[..6]);
    for (i, g) in SCALOGRAM_GEARS.iter().enumerate() {
        v[PINION + i] = r.speed_rad_s[pinion(*g)];
    }
    v
}

/// The time axis and the plotted signals (`PLOTTED` columns), full rate or reduced.
pub struct PlotData {
    pub t_s: Vec<f64>,
    pub columns: [Vec<f64>; PLOTTED],
}

impl PlotData {
    pub fn from_envelope(e: PlotEnvelope) -> PlotData {
        let (t_s, columns) = e.finish();
        PlotData { t_s, columns }
    }

    /// A whole recording, reduced the same way.
    pub fn from_recording(r: &Recording) -> PlotData {
        let mut e = PlotEnvelope::new(r.len() as u64);
        for k in 0..r.len() {
            e.push(r.t_s[k], &plotted(&r.row(k)));
        }
        PlotData::from_envelope(e)
    }

    fn rpm(&self, i: usize) -> Vec<f64> {
        self.columns[i].iter().map(|w| w * RAD_S_TO_RPM).collect()
    }
}

/// The scalogram of one gear's relative motion (in um) for a run of `ticks` ticks, fed tick
/// by tick: bounded memory and resolution (`SCALOGRAM_COLUMNS`).
pub fn scalogram_stream(scenario: &Scenario, ticks: u64) -> anyhow::Result<StreamingScalogram> {
    let fs = scenario.rate_hz;
    let freqs = wavelet::log_spaced_hz(20.0, (fs / 2.0 * 0.6).min(3000.0), SCALOGRAM_FREQS);
    let duration_s = ticks as f64 / fs;
    let columns = ((duration_s * SCALOGRAM_COLUMN_RATE_HZ).ceil() as usize).min(SCALOGRAM_COLUMNS);
    let opts = wavelet::MorletOptions {
        omega0: 6.0,
        output_rate_hz: None,
        t_start_s: 1.0 / fs,
    };
    Ok(StreamingScalogram::new(fs, &freqs, &opts, ticks, columns)?)
}

/// The time plots of a run from its recording (full rate or decimated): speeds (paper Figs.
/// 9-10), relative motion of the six pairs (Figs. 11-12) and the rattle map (Figs. 4-7).
pub fn time_plots(
    dir: &Path,
    scenario: &Scenario,
    s: &RunSummary,
    r: &Recording,
) -> anyhow::Result<()> {
    time_plots_of(dir, scenario, s, &PlotData::from_recording(r))
}

/// [`time_plots`] from the plotted signals.
pub fn time_plots_of(
    dir: &Path,
    scenario: &Scenario,
    s: &RunSummary,
    d: &PlotData,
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
    let (f, c1, c2) = (d.rpm(0), d.rpm(1), d.rpm(2));
    // The shift quality's source signal under the same shift windows, in a panel of its own
    // (the speed plot's scale in rpm would flatten it).
    plots::speeds_and_panel_png(
        &dir.join("speeds.png"),
        &format!(
            "{}: flywheel and clutch speeds (paper Figs. 9-10)",
            s.scenario
        ),
        &d.t_s,
        &[
            ("flywheel", &f),
            ("clutch 1 (odd shaft)", &c1),
            ("clutch 2 (even shaft)", &c2),
        ],
        "speed [rpm]",
        (
            "vehicle acceleration",
            &[("vehicle", &d.columns[ACCELERATION])],
            "acceleration [m/s^2]",
        ),
        &windows,
    )?;
    let pairs: Vec<(&str, &[f64])> = (0..6)
        .map(|m| (MESH_NAMES[m], d.columns[MESH_X + m].as_slice()))
        .collect();
    plots::relative_motion_png(
        &dir.join("relative_motion.png"),
        &format!(
            "{}: relative motion of the six pairs, +/-b band (paper Figs. 11-12)",
            s.scenario
        ),
        &d.t_s,
        &pairs,
        params.mesh.half_backlash_m,
        &windows,
    )?;
    rattle_map(dir, s)
}

/// The rattle map (paper Figs. 4-7): meshes x phases, from the summary.
fn rattle_map(dir: &Path, s: &RunSummary) -> anyhow::Result<()> {
    let phase_windows: Vec<TimeWindow> = s
        .phases
        .iter()
        .filter(|p| p.t1_s > p.t0_s)
        .map(|p| (p.t0_s, p.t1_s, p.name.as_str()))
        .collect();
    if phase_windows.is_empty() {
        return Ok(());
    }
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
    Ok(())
}

/// `scalogram_g{g}.png` of gear `g` (the `i`-th of [`SCALOGRAM_GEARS`]) with the mesh
/// frequency line (pinion speed x pinion teeth) from the plotted pinion speed.
pub fn scalogram_plot(
    dir: &Path,
    scenario: &Scenario,
    s: &RunSummary,
    i: usize,
    sc: &Scalogram,
    d: &PlotData,
) -> anyhow::Result<()> {
    let PlantSpec::DriveLine { params, .. } = &scenario.plant else {
        anyhow::bail!("not a driveline scenario");
    };
    let g = SCALOGRAM_GEARS[i];
    let teeth = params.gears[g - 1].pinion_teeth;
    let line = wavelet::mesh_frequency_line(&d.t_s, &d.columns[PINION + i], teeth, PLOT_POINTS);
    let label = format!("mesh frequency (shaft speed x {teeth} teeth)");
    plots::scalogram_png(
        &dir.join(format!("scalogram_g{g}.png")),
        &format!(
            "{}: Morlet scalogram of gear {g} relative motion (paper Figs. 13-15)",
            s.scenario
        ),
        sc,
        "um",
        &[Overlay {
            label: &label,
            points: &line,
        }],
    )?;
    Ok(())
}

/// Every plot of a run recorded in memory: the same as a streamed run draws.
pub fn driveline_plots(
    dir: &Path,
    scenario: &Scenario,
    run: &crate::lockstep::LockstepRun,
) -> anyhow::Result<()> {
    let r = &run.recording;
    let data = PlotData::from_recording(r);
    time_plots_of(dir, scenario, &run.summary, &data)?;
    for (i, g) in SCALOGRAM_GEARS.iter().enumerate() {
        let mut sc = scalogram_stream(scenario, r.len() as u64)?;
        r.mesh_x_m.iter().for_each(|x| sc.push(x[g - 1] * 1e6));
        scalogram_plot(dir, scenario, &run.summary, i, &sc.finish()?, &data)?;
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
