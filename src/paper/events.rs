//! The paper's events located in a lockstep run, one definition each, shared by the report and
//! the tests: the 3rd-gear pre-selection on the odd shaft, a phase by name, and where gear 2's
//! scalogram ridge sits against its mesh frequency.

use crate::lockstep::{LockstepRun, Recording};
use crate::quality::BandRms;
use crate::summary::{PhaseRecord, RunSummary};
use dct_model::driveline::{pinion, F};
use dct_report::wavelet;
use std::f64::consts::PI;
use std::ops::Range;

/// A phase of a run by its name ("crossing 1-2").
pub fn phase<'a>(s: &'a RunSummary, name: &str) -> Option<&'a PhaseRecord> {
    s.phases.iter().find(|p| p.name == name)
}

/// The odd shaft's pre-selection of 3rd, the same definition for both strategies: from the
/// last tick before 3rd's dog engages at which the odd shaft's fork was still in neutral or in
/// 1st, to that engagement (fork travel and cone slip: what the paper's "3rd gear
/// pre-selection" does to the odd shaft). The tick range; `None` when 3rd never engaged.
pub fn third_preselection(rec: &Recording) -> Option<Range<usize>> {
    let engaged3 = rec.engaged_gear.iter().position(|e| e[0] == 3)?;
    let start = (0..engaged3)
        .rev()
        .find(|&k| rec.engaged_gear[k][0] != 0 || rec.fork_mm[k][0].abs() < 0.05)?;
    Some(start..engaged3)
}

/// Zero-phase band RMS (band `band_hz`, tick `dt_s`) of `body`'s speed over `ticks` (rad/s).
pub fn speed_band_rms(
    rec: &Recording,
    ticks: Range<usize>,
    body: usize,
    band_hz: [f64; 2],
    dt_s: f64,
) -> f64 {
    let mut band = BandRms::new(band_hz, dt_s);
    for k in ticks {
        band.push(rec.speed_rad_s[k][body]);
    }
    band.rms()
}

/// Where the scalogram ridge of a gear's relative motion sits against its mesh frequency.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RidgeCheck {
    /// Instants (5 ms) compared.
    pub checked: usize,
    /// ... with the ridge within one frequency bin of teeth x shaft speed.
    pub within: usize,
    /// Instants skipped: an engine order within two bins of the mesh frequency, or the mesh
    /// frequency below the band.
    pub skipped: usize,
    /// The worst distance from the mesh frequency, in bins.
    pub worst_bins: f64,
    /// One bin, as a fraction (1.7 %).
    pub bin: f64,
    /// Mean mesh frequency over the instants checked (Hz).
    pub mean_mesh_hz: f64,
    /// Mean pinion (shaft) speed over the instants checked (rpm).
    pub mean_shaft_rpm: f64,
}

/// Compares the Morlet ridge of gear `g`'s relative motion with `teeth` x its pinion's speed
/// over `t0_s..t1_s`, where no engine order (2, 4, 6, ... x crank speed) lies within two
/// frequency bins of it (there the ridge could be the engine's). The scalogram's output sample
/// `t` is the maximum over [t, t + 5 ms): it is compared with the mesh frequency over that
/// interval (the shaft speeds up fast in a synchronisation).
pub fn ridge_against_mesh_frequency(
    run: &LockstepRun,
    rate_hz: f64,
    g: usize,
    teeth: f64,
    t0_s: f64,
    t1_s: f64,
) -> Result<RidgeCheck, String> {
    let rec = &run.recording;
    let x_um: Vec<f64> = rec.mesh_x_m.iter().map(|x| x[g - 1] * 1e6).collect();
    // 1.7 % bins: finer than the ridge's width, so that "within one bin" is a sharp check.
    let freqs = wavelet::log_spaced_hz(50.0, 3000.0, 240);
    let bin = (freqs[1] / freqs[0]).ln();
    let pool_s = 1.0 / 200.0;
    let opts = wavelet::MorletOptions {
        omega0: 12.0,
        output_rate_hz: Some(1.0 / pool_s),
        t_start_s: 0.0,
    };
    let scal =
        wavelet::morlet_scalogram_with(&x_um, rate_hz, &freqs, &opts).map_err(|e| e.to_string())?;
    let rev_hz = |k: usize, body: usize| rec.speed_rad_s[k][body].abs() / (2.0 * PI);
    let last = rec.t_s.len().saturating_sub(1);
    let (i0, i1) = match (scal.time_index(t0_s + 0.02), scal.time_index(t1_s - 0.02)) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(format!("{t0_s:.3}-{t1_s:.3} s is not in the run")),
    };
    let mut c = RidgeCheck {
        checked: 0,
        within: 0,
        skipped: 0,
        worst_bins: 0.0,
        bin,
        mean_mesh_hz: 0.0,
        mean_shaft_rpm: 0.0,
    };
    // Distance (in bins) from a frequency to the interval [lo, hi].
    let bins_from = |f: f64, lo: f64, hi: f64| (lo / f).ln().max((f / hi).ln()).max(0.0) / bin;
    for ti in i0..=i1 {
        let t = scal.t_s()[ti];
        let k0 = ((t * rate_hz) as usize).min(last);
        let k1 = (((t + pool_s) * rate_hz) as usize).min(last);
        let range = |body: usize, scale: f64| {
            (k0..=k1)
                .map(|k| scale * rev_hz(k, body))
                .fold((f64::INFINITY, 0.0f64), |(lo, hi), f| {
                    (lo.min(f), hi.max(f))
                })
        };
        let (mesh_lo, mesh_hi) = range(pinion(g), teeth);
        let (crank_lo, crank_hi) = range(F, 1.0);
        let order = (0.5 * mesh_lo / crank_hi).floor().max(1.0) * 2.0;
        let coincides = [order, order + 2.0].iter().any(|&o| {
            bins_from(o * crank_lo, mesh_lo, mesh_hi) < 2.0
                || bins_from(o * crank_hi, mesh_lo, mesh_hi) < 2.0
        });
        if mesh_lo < 4.0 * freqs[0] || coincides {
            c.skipped += 1;
            continue;
        }
        // The ridge above the engine's 4th order and the wheel's slow drift across its backlash.
        let lowest = freqs
            .iter()
            .position(|&f| f >= (4.0 * crank_lo).min(0.5 * mesh_lo))
            .unwrap_or(0);
        let ridge = (lowest..freqs.len())
            .max_by(|&i, &j| {
                scal.magnitude(i, ti)
                    .unwrap_or(0.0)
                    .total_cmp(&scal.magnitude(j, ti).unwrap_or(0.0))
            })
            .map_or(0.0, |i| freqs[i]);
        let off = bins_from(ridge, mesh_lo, mesh_hi);
        c.checked += 1;
        c.within += usize::from(off <= 1.0);
        c.worst_bins = c.worst_bins.max(off);
        c.mean_mesh_hz += 0.5 * (mesh_lo + mesh_hi);
        c.mean_shaft_rpm += 30.0 * (mesh_lo + mesh_hi) / teeth;
    }
    if c.checked > 0 {
        c.mean_mesh_hz /= c.checked as f64;
        c.mean_shaft_rpm /= c.checked as f64;
    }
    Ok(c)
}

/// Mean Morlet magnitude (um) of a gear's relative motion over `t0_s..t1_s` in 50-3000 Hz:
/// the "amplitude" the paper's Figs. 13-15 colour, reduced to one number per run.
pub fn mean_scalogram_magnitude_um(
    rec: &Recording,
    rate_hz: f64,
    g: usize,
    t0_s: f64,
    t1_s: f64,
) -> Result<f64, String> {
    let x_um: Vec<f64> = rec.mesh_x_m.iter().map(|x| x[g - 1] * 1e6).collect();
    let freqs = wavelet::log_spaced_hz(50.0, 3000.0, 48);
    let opts = wavelet::MorletOptions {
        omega0: 6.0,
        output_rate_hz: Some(200.0),
        t_start_s: 0.0,
    };
    let scal =
        wavelet::morlet_scalogram_with(&x_um, rate_hz, &freqs, &opts).map_err(|e| e.to_string())?;
    let times: Vec<usize> = (0..scal.n_times())
        .filter(|&ti| (t0_s..t1_s).contains(&scal.t_s()[ti]))
        .collect();
    if times.is_empty() {
        return Err(format!("{t0_s:.3}-{t1_s:.3} s is not in the run"));
    }
    let mut sum = 0.0;
    for fi in 0..freqs.len() {
        sum += times
            .iter()
            .map(|&ti| scal.magnitude(fi, ti).unwrap_or(0.0))
            .sum::<f64>();
    }
    Ok(sum / (times.len() * freqs.len()) as f64)
}
