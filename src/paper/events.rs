//! The paper's events located in a lockstep run, one definition each, shared by the report and
//! the tests: the 3rd-gear pre-selection on the odd shaft, a phase by name, and where gear 2's
//! scalogram ridge sits against its mesh frequency.

use crate::lockstep::{LockstepRun, Recording};
use crate::quality::BandRms;
use crate::summary::{PhaseRecord, RunSummary};
use dct_model::driveline::{pinion, F};
use dct_report::wavelet;
use std::f64::consts::PI;
use std::ops::{Range, RangeInclusive};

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
    // 1.7 % bins: finer than the ridge's width, so that "within one bin" is a sharp check.
    let freqs = wavelet::log_spaced_hz(50.0, 3000.0, 240);
    let bin = (freqs[1] / freqs[0]).ln();
    let opts = wavelet::MorletOptions {
        omega0: 12.0,
        output_rate_hz: Some(1.0 / RIDGE_POOL_S),
        t_start_s: 0.0,
    };
    let scal = wavelet::morlet_scalogram_with(&mesh_motion_um(rec, g), rate_hz, &freqs, &opts)
        .map_err(|e| e.to_string())?;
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
    for ti in i0..=i1 {
        let t = scal.t_s()[ti];
        let k0 = ((t * rate_hz) as usize).min(last);
        let k1 = (((t + RIDGE_POOL_S) * rate_hz) as usize).min(last);
        let mesh = rev_hz_range(rec, k0..=k1, pinion(g), teeth);
        let crank = rev_hz_range(rec, k0..=k1, F, 1.0);
        if mesh.0 < 4.0 * freqs[0] || engine_order_near(mesh, crank, bin) {
            c.skipped += 1;
            continue;
        }
        // The ridge above the engine's 4th order and the wheel's slow drift across its backlash.
        let ridge = ridge_hz(&scal, ti, &freqs, (4.0 * crank.0).min(0.5 * mesh.0));
        c.add(bins_from(ridge, mesh, bin), mesh, teeth);
    }
    if c.checked > 0 {
        c.mean_mesh_hz /= c.checked as f64;
        c.mean_shaft_rpm /= c.checked as f64;
    }
    Ok(c)
}

/// The ridge scalogram's output period: each output sample is the maximum over this much
/// of the record (s).
const RIDGE_POOL_S: f64 = 1.0 / 200.0;

impl RidgeCheck {
    /// One instant checked: the ridge `off_bins` from the mesh band `mesh_hz` (lo, hi).
    fn add(&mut self, off_bins: f64, (mesh_lo, mesh_hi): (f64, f64), teeth: f64) {
        self.checked += 1;
        self.within += usize::from(off_bins <= 1.0);
        self.worst_bins = self.worst_bins.max(off_bins);
        self.mean_mesh_hz += 0.5 * (mesh_lo + mesh_hi);
        self.mean_shaft_rpm += 30.0 * (mesh_lo + mesh_hi) / teeth;
    }
}

/// Gear `g`'s relative motion along the pitch line, in µm.
fn mesh_motion_um(rec: &Recording, g: usize) -> Vec<f64> {
    rec.mesh_x_m.iter().map(|x| x[g - 1] * 1e6).collect()
}

/// The lowest and highest revolutions per second of `body` over `ticks`, times `scale`
/// (the teeth: a mesh frequency), Hz.
fn rev_hz_range(
    rec: &Recording,
    ticks: RangeInclusive<usize>,
    body: usize,
    scale: f64,
) -> (f64, f64) {
    ticks
        .map(|k| scale * (rec.speed_rad_s[k][body].abs() / (2.0 * PI)))
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), f| {
            (lo.min(f), hi.max(f))
        })
}

/// Distance, in bins of `bin` (the log of the grid's ratio), from frequency `f` to the band
/// (lo, hi); 0 inside it.
fn bins_from(f: f64, (lo, hi): (f64, f64), bin: f64) -> f64 {
    (lo / f).ln().max((f / hi).ln()).max(0.0) / bin
}

/// Whether an engine order (2, 4, 6, ... x crank speed; the two at and above the mesh band)
/// lies within two bins of the mesh band: there the ridge could be the engine's.
fn engine_order_near(mesh: (f64, f64), (crank_lo, crank_hi): (f64, f64), bin: f64) -> bool {
    let order = (0.5 * mesh.0 / crank_hi).floor().max(1.0) * 2.0;
    [order, order + 2.0].iter().any(|&o| {
        bins_from(o * crank_lo, mesh, bin) < 2.0 || bins_from(o * crank_hi, mesh, bin) < 2.0
    })
}

/// The frequency of the largest magnitude at output sample `ti`, from `floor_hz` up.
fn ridge_hz(scal: &wavelet::Scalogram, ti: usize, freqs: &[f64], floor_hz: f64) -> f64 {
    let lowest = freqs.iter().position(|&f| f >= floor_hz).unwrap_or(0);
    (lowest..freqs.len())
        .max_by(|&i, &j| {
            scal.magnitude(i, ti)
                .unwrap_or(0.0)
                .total_cmp(&scal.magnitude(j, ti).unwrap_or(0.0))
        })
        .map_or(0.0, |i| freqs[i])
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
    let x_um = mesh_motion_um(rec, g);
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
