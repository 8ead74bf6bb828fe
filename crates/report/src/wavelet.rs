//! Complex Morlet continuous wavelet transform (scalogram) of a sampled signal,
//! the time-frequency picture the paper uses for mesh relative motion (Figs. 13-15).
//!
//! How it is computed, and why it stays cheap:
//! - The mean is removed and the signal zero-padded (to soften the wrap-around of the
//!   circular convolution), then transformed once with a forward FFT at full rate.
//! - For each analysis frequency `f` the spectrum is multiplied by the Morlet wavelet's
//!   spectrum, which is analytic (zero for negative frequencies) and band-limited to
//!   about `f·(1 ± 6/ω0)`. Because the product is band-limited, it is inverse-transformed
//!   with a *shorter* inverse FFT: only the bins up to the band edge of the highest
//!   analysis frequency are kept. That is exact decimation in the frequency domain: the
//!   output is the full-rate transform sampled at the reduced output rate, with no
//!   separate low-pass filter and no aliasing. A 10 s signal at 10 kHz analysed up to
//!   500 Hz costs one 100 k-point FFT plus one ~9 k-point inverse FFT per frequency.
//! - Optionally ([`MorletOptions::output_rate_hz`]) the magnitudes are further reduced to
//!   a coarser time grid by taking the *maximum* over each output interval, so short
//!   rattle impacts are never lost between output samples.
//!
//! Normalisation: magnitudes are in the signal's units and a stationary sine of amplitude
//! `A` gives `|W| ≈ A` at its own frequency, whatever the frequency (amplitude, not energy,
//! normalisation: what an NVH engineer reads off a spectrum).
//!
//! Magnitudes below 1e-10 of the signal's largest absolute sample are round-off and read 0,
//! so a constant signal has no ridge.
//!
//! Edge effect: values within [`Scalogram::edge_effect_s`] of either end of the signal see
//! the zero padding and read low.

use std::f64::consts::PI;
use std::ops::Range;

use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;

/// Wavelet spectrum below this fraction of its peak is treated as zero (exp(-18) ≈ 1.5e-8).
const BAND_HALF_WIDTH_SIGMAS: f64 = 6.0;
/// Magnitudes below this fraction of the signal's largest absolute sample are FFT
/// round-off (e.g. what is left of a constant after mean removal) and are set to 0.
const ROUND_OFF_FLOOR: f64 = 1e-10;
/// Zero padding at the end of the signal, in time-domain standard deviations of the widest
/// (lowest-frequency) wavelet.
const PAD_SIGMAS: f64 = 4.0;

/// Why a scalogram could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WaveletError {
    /// The signal has fewer than two samples.
    #[error("signal too short: {0} samples, need at least 2")]
    SignalTooShort(usize),
    /// A sample is NaN or infinite; the FFT would smear it over the whole result.
    #[error("signal sample {index} is not finite ({value})")]
    NonFiniteSample {
        /// Index of the first bad sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The sampling rate is not a finite positive number.
    #[error("sampling rate must be finite and > 0 Hz, got {0}")]
    BadSampleRate(f64),
    /// No analysis frequency was given.
    #[error("no analysis frequencies given")]
    NoFrequencies,
    /// An analysis frequency is not in (0, fs/2) or the list is not strictly increasing.
    #[error("analysis frequency #{index} = {freq_hz} Hz is invalid: {why}")]
    BadFrequency {
        /// Index in the frequency list.
        index: usize,
        /// The offending value.
        freq_hz: f64,
        /// What is wrong with it.
        why: &'static str,
    },
    /// ω0 is not a finite number >= 1.
    #[error("Morlet omega0 must be finite and >= 1 (6 is usual), got {0}")]
    BadOmega0(f64),
    /// The requested output rate is not a finite positive number.
    #[error("output rate must be finite and > 0 Hz, got {0}")]
    BadOutputRate(f64),
}

/// Options of [`morlet_scalogram_with`].
#[derive(Debug, Clone, PartialEq)]
pub struct MorletOptions {
    /// Morlet centre frequency ω0 in radians per time-domain standard deviation: the
    /// trade-off between time resolution (small) and frequency resolution (large).
    /// 6 is the usual choice; the relative frequency resolution is about 1/ω0.
    pub omega0: f64,
    /// Time grid of the result [Hz]. `None`: the lowest rate that represents the
    /// transform exactly (about `1 + 6/ω0` times the highest analysis frequency).
    /// A lower rate keeps the maximum magnitude over each output interval.
    pub output_rate_hz: Option<f64>,
    /// Time of the signal's first sample [s]; the result's times start there.
    pub t_start_s: f64,
}

impl Default for MorletOptions {
    fn default() -> Self {
        Self {
            omega0: 6.0,
            output_rate_hz: None,
            t_start_s: 0.0,
        }
    }
}

/// Magnitude of a continuous wavelet transform on a (time x frequency) grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Scalogram {
    freqs_hz: Vec<f64>,
    t_s: Vec<f64>,
    /// Row-major by frequency: `mag[fi * t_s.len() + ti]`, in the signal's units.
    mag: Vec<f64>,
    omega0: f64,
}

impl Scalogram {
    /// Analysis frequencies [Hz], strictly increasing.
    pub fn freqs_hz(&self) -> &[f64] {
        &self.freqs_hz
    }

    /// Output times [s], uniformly spaced.
    pub fn t_s(&self) -> &[f64] {
        &self.t_s
    }

    /// The Morlet ω0 used.
    pub fn omega0(&self) -> f64 {
        self.omega0
    }

    /// Number of output times.
    pub fn n_times(&self) -> usize {
        self.t_s.len()
    }

    /// Number of analysis frequencies.
    pub fn n_freqs(&self) -> usize {
        self.freqs_hz.len()
    }

    /// Magnitudes at one frequency over time (signal units), or `None` if out of range.
    pub fn row(&self, freq_index: usize) -> Option<&[f64]> {
        let n = self.t_s.len();
        self.mag.get(freq_index * n..(freq_index + 1) * n)
    }

    /// Magnitude at one grid point (signal units), or `None` if out of range.
    pub fn magnitude(&self, freq_index: usize, t_index: usize) -> Option<f64> {
        if t_index >= self.t_s.len() {
            return None;
        }
        self.row(freq_index).map(|r| r[t_index])
    }

    /// Largest magnitude anywhere (0 for an all-zero transform).
    pub fn max_magnitude(&self) -> f64 {
        self.mag
            .iter()
            .copied()
            .filter(|m| m.is_finite())
            .fold(0.0, f64::max)
    }

    /// Index of the output time nearest to `t_s`, or `None` outside the time span.
    pub fn time_index(&self, t_s: f64) -> Option<usize> {
        let (first, last) = (*self.t_s.first()?, *self.t_s.last()?);
        if !t_s.is_finite() || t_s < first || t_s > last {
            return None;
        }
        let dt = if self.t_s.len() > 1 {
            (last - first) / (self.t_s.len() - 1) as f64
        } else {
            1.0
        };
        let i = ((t_s - first) / dt).round() as usize;
        Some(i.min(self.t_s.len() - 1))
    }

    /// How long [s] the transform at `freq_index` is disturbed by each end of the signal
    /// (the e-folding time √2·ω0/(2πf) of the Morlet's power, the "cone of influence").
    pub fn edge_effect_s(&self, freq_index: usize) -> Option<f64> {
        let f = *self.freqs_hz.get(freq_index)?;
        Some(std::f64::consts::SQRT_2 * self.omega0 / (2.0 * PI * f))
    }

    /// Frequency [Hz] of the largest magnitude at output time `t_index` (refined between
    /// grid frequencies by a parabola through the peak), or `None` if the index is out of
    /// range or the transform is zero there.
    pub fn ridge_hz(&self, t_index: usize) -> Option<f64> {
        if t_index >= self.t_s.len() {
            return None;
        }
        let n = self.t_s.len();
        let column: Vec<f64> = (0..self.freqs_hz.len())
            .map(|fi| self.mag[fi * n + t_index])
            .collect();
        self.peak_frequency(&column)
    }

    /// Frequency [Hz] of the largest *time-averaged* magnitude over the output times in
    /// `window_s` (seconds, half-open), or `None` if no output time falls inside or the
    /// transform is zero there. Averaging makes it robust to single impacts.
    pub fn ridge_over(&self, window_s: Range<f64>) -> Option<f64> {
        let cols: Vec<usize> = (0..self.t_s.len())
            .filter(|&i| self.t_s[i] >= window_s.start && self.t_s[i] < window_s.end)
            .collect();
        if cols.is_empty() {
            return None;
        }
        let n = self.t_s.len();
        let mean: Vec<f64> = (0..self.freqs_hz.len())
            .map(|fi| cols.iter().map(|&ti| self.mag[fi * n + ti]).sum::<f64>() / cols.len() as f64)
            .collect();
        self.peak_frequency(&mean)
    }

    fn peak_frequency(&self, values: &[f64]) -> Option<f64> {
        let (imax, vmax) = values
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        if vmax <= 0.0 {
            return None;
        }
        let f = &self.freqs_hz;
        if imax == 0 || imax + 1 >= values.len() {
            return Some(f[imax]);
        }
        // Parabola through the three points around the peak, in index space; the
        // fractional index maps to frequency geometrically (exact for log grids,
        // within a fraction of a step for linear ones).
        let (a, b, c) = (values[imax - 1], vmax, values[imax + 1]);
        let denom = a - 2.0 * b + c;
        let delta = if denom < 0.0 {
            (0.5 * (a - c) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let (lo, hi) = if delta >= 0.0 {
            (f[imax], f[imax + 1])
        } else {
            (f[imax - 1], f[imax])
        };
        let frac = if delta >= 0.0 { delta } else { 1.0 + delta };
        Some(lo * (hi / lo).powf(frac))
    }
}

/// `n` frequencies spaced evenly on a log axis from `lo_hz` to `hi_hz` inclusive
/// (empty if the bounds are not finite, positive and increasing, or `n == 0`).
pub fn log_spaced_hz(lo_hz: f64, hi_hz: f64, n: usize) -> Vec<f64> {
    let ok = lo_hz.is_finite() && hi_hz.is_finite() && lo_hz > 0.0 && hi_hz > lo_hz;
    match (ok, n) {
        (false, _) | (_, 0) => Vec::new(),
        (true, 1) => vec![lo_hz],
        (true, _) => (0..n)
            .map(|i| lo_hz * (hi_hz / lo_hz).powf(i as f64 / (n - 1) as f64))
            .collect(),
    }
}

/// The mesh (tooth-passing) frequency line for a scalogram overlay: `(t_s, f_hz)` with
/// `f = |ω_shaft|/(2π) · teeth`, at most `max_points` points (evenly picked; the line is
/// slow next to the sampling rate). Non-finite samples stay NaN: the plot breaks the line
/// there. Mismatched lengths use the shorter slice.
pub fn mesh_frequency_line(
    t_s: &[f64],
    shaft_speed_rad_s: &[f64],
    teeth: u32,
    max_points: usize,
) -> Vec<(f64, f64)> {
    let n = t_s.len().min(shaft_speed_rad_s.len());
    if n == 0 || max_points == 0 {
        return Vec::new();
    }
    let step = n.div_ceil(max_points).max(1);
    (0..n)
        .step_by(step)
        .map(|i| {
            let f = shaft_speed_rad_s[i].abs() / (2.0 * PI) * f64::from(teeth);
            (t_s[i], if f.is_finite() { f } else { f64::NAN })
        })
        .collect()
}

/// Morlet scalogram with default options and the given ω0; see [`morlet_scalogram_with`].
pub fn morlet_scalogram(
    signal: &[f64],
    fs_hz: f64,
    freqs_hz: &[f64],
    omega0: f64,
) -> Result<Scalogram, WaveletError> {
    morlet_scalogram_with(
        signal,
        fs_hz,
        freqs_hz,
        &MorletOptions {
            omega0,
            ..MorletOptions::default()
        },
    )
}

/// Magnitude of the complex Morlet CWT of `signal` (sampled at `fs_hz`) at `freqs_hz`
/// (strictly increasing, each in (0, fs/2)). See the module documentation for the method,
/// decimation and normalisation.
pub fn morlet_scalogram_with(
    signal: &[f64],
    fs_hz: f64,
    freqs_hz: &[f64],
    options: &MorletOptions,
) -> Result<Scalogram, WaveletError> {
    validate(signal, fs_hz, freqs_hz, options)?;
    let omega0 = options.omega0;
    let n = signal.len();
    let f_min = freqs_hz[0];
    let f_max = freqs_hz[freqs_hz.len() - 1];

    // Zero padding: enough for the widest wavelet to die out, never more than the signal.
    let sigma_t_max_s = omega0 / (2.0 * PI * f_min);
    let pad = ((PAD_SIGMAS * sigma_t_max_s * fs_hz).ceil() as usize).min(n);
    let n_fft = next_smooth(n + pad);

    let floor = ROUND_OFF_FLOOR * signal.iter().fold(0.0, |a: f64, x| a.max(x.abs()));
    let mut planner = FftPlanner::<f64>::new();
    let spectrum = centred_spectrum(signal, n_fft, &mut planner);
    let df_hz = fs_hz / n_fft as f64;
    let OutputGrid { m, dt_s, n_out } = output_grid(n, fs_hz, n_fft, f_max, options);

    let inverse = planner.plan_fft_inverse(m);
    let mut scratch = vec![Complex64::new(0.0, 0.0); inverse.get_inplace_scratch_len()];
    let mut buf = vec![Complex64::new(0.0, 0.0); m];
    let mut mag = Vec::with_capacity(freqs_hz.len() * n_out);
    // Only bins below n_fft/2 are positive frequencies; the analytic wavelet is zero above.
    let positive_bins = m.min(n_fft / 2 + 1);
    for &f in freqs_hz {
        buf.iter_mut().for_each(|b| *b = Complex64::new(0.0, 0.0));
        let sigma_f_hz = f / omega0;
        let k_lo = (((f - BAND_HALF_WIDTH_SIGMAS * sigma_f_hz) / df_hz)
            .floor()
            .max(1.0)) as usize;
        let k_hi = (((f + BAND_HALF_WIDTH_SIGMAS * sigma_f_hz) / df_hz).ceil() as usize)
            .min(positive_bins.saturating_sub(1));
        let peak = morlet_response(f, f, omega0);
        // Factor 2: the analytic wavelet sees only the positive-frequency half of a sine.
        let gain = 2.0 / (peak * n_fft as f64);
        for k in k_lo..=k_hi {
            buf[k] = spectrum[k] * (gain * morlet_response(k as f64 * df_hz, f, omega0));
        }
        inverse.process_with_scratch(&mut buf, &mut scratch);
        mag.extend(buf[..n_out].iter().map(|c| {
            let m = c.norm();
            if m > floor {
                m
            } else {
                0.0
            }
        }));
    }

    let t_s: Vec<f64> = (0..n_out)
        .map(|j| options.t_start_s + j as f64 * dt_s)
        .collect();
    let (mag, t_s) = match options.output_rate_hz {
        Some(rate) if rate < 1.0 / dt_s => max_pool(&mag, freqs_hz.len(), &t_s, dt_s, rate),
        _ => (mag, t_s),
    };
    Ok(Scalogram {
        freqs_hz: freqs_hz.to_vec(),
        t_s,
        mag,
        omega0,
    })
}

/// The spectrum of `signal` less its mean, zero-padded to `n_fft` points.
fn centred_spectrum(signal: &[f64], n_fft: usize, planner: &mut FftPlanner<f64>) -> Vec<Complex64> {
    let mean = signal.iter().sum::<f64>() / signal.len() as f64;
    let mut spectrum: Vec<Complex64> = signal
        .iter()
        .map(|&x| Complex64::new(x - mean, 0.0))
        .chain(std::iter::repeat(Complex64::new(0.0, 0.0)))
        .take(n_fft)
        .collect();
    planner.plan_fft_forward(n_fft).process(&mut spectrum);
    spectrum
}

/// The decimated complex output of every band.
struct OutputGrid {
    /// Points of the inverse FFT.
    m: usize,
    /// Output sample spacing (s).
    dt_s: f64,
    /// Output samples that lie on the signal, not on the padding.
    n_out: usize,
}

/// The output rate: the analytic band [0, f_top) of the highest frequency must fit below it
/// (or the asked `output_rate_hz`, if higher).
fn output_grid(
    n: usize,
    fs_hz: f64,
    n_fft: usize,
    f_max: f64,
    options: &MorletOptions,
) -> OutputGrid {
    let df_hz = fs_hz / n_fft as f64;
    let f_top_hz = f_max * (1.0 + BAND_HALF_WIDTH_SIGMAS / options.omega0);
    let exact_rate_hz = match options.output_rate_hz {
        Some(r) if r > f_top_hz => r,
        _ => f_top_hz,
    };
    let m = next_smooth(((exact_rate_hz / df_hz).ceil() as usize).max(2)).min(n_fft);
    let dt_s = n_fft as f64 / (m as f64 * fs_hz);
    let n_out = (((n as f64 / fs_hz) / dt_s).ceil() as usize).clamp(1, m);
    OutputGrid { m, dt_s, n_out }
}

/// Spectrum of the (admissibility-corrected) Morlet wavelet centred on `f_c_hz`, at `f_hz`:
/// `exp(-(sω-ω0)²/2) - exp(-ω0²/2)·exp(-(sω)²/2)` with `s = ω0/(2π f_c)`. The correction
/// makes it zero-mean, which matters only for small ω0.
fn morlet_response(f_hz: f64, f_c_hz: f64, omega0: f64) -> f64 {
    let s_omega = omega0 * f_hz / f_c_hz;
    (-(s_omega - omega0).powi(2) / 2.0).exp() - (-(omega0 * omega0 + s_omega * s_omega) / 2.0).exp()
}

fn validate(
    signal: &[f64],
    fs_hz: f64,
    freqs_hz: &[f64],
    options: &MorletOptions,
) -> Result<(), WaveletError> {
    if signal.len() < 2 {
        return Err(WaveletError::SignalTooShort(signal.len()));
    }
    if let Some((index, &value)) = signal.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(WaveletError::NonFiniteSample { index, value });
    }
    validate_setup(fs_hz, freqs_hz, options)
}

/// The checks of everything but the signal (shared with the streaming transform).
fn validate_setup(
    fs_hz: f64,
    freqs_hz: &[f64],
    options: &MorletOptions,
) -> Result<(), WaveletError> {
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(WaveletError::BadSampleRate(fs_hz));
    }
    if freqs_hz.is_empty() {
        return Err(WaveletError::NoFrequencies);
    }
    for (index, &freq_hz) in freqs_hz.iter().enumerate() {
        let why = if !(freq_hz.is_finite() && freq_hz > 0.0) {
            Some("must be finite and > 0")
        } else if freq_hz >= fs_hz / 2.0 {
            Some("must be below the Nyquist frequency fs/2")
        } else if index > 0 && freq_hz <= freqs_hz[index - 1] {
            Some("frequencies must be strictly increasing")
        } else {
            None
        };
        if let Some(why) = why {
            return Err(WaveletError::BadFrequency {
                index,
                freq_hz,
                why,
            });
        }
    }
    if !(options.omega0.is_finite() && options.omega0 >= 1.0) {
        return Err(WaveletError::BadOmega0(options.omega0));
    }
    if let Some(rate) = options.output_rate_hz {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(WaveletError::BadOutputRate(rate));
        }
    }
    if !options.t_start_s.is_finite() {
        return Err(WaveletError::BadOutputRate(options.t_start_s));
    }
    Ok(())
}

/// Reduce each frequency row to a coarser time grid (`rate_hz`), keeping the maximum of
/// each interval so short impacts survive.
fn max_pool(
    mag: &[f64],
    n_freqs: usize,
    t_s: &[f64],
    dt_s: f64,
    rate_hz: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n_in = t_s.len();
    let per_out = (1.0 / (rate_hz * dt_s)).max(1.0);
    let n_out = ((n_in as f64 / per_out).ceil() as usize).max(1);
    let mut pooled = Vec::with_capacity(n_freqs * n_out);
    for fi in 0..n_freqs {
        let row = &mag[fi * n_in..(fi + 1) * n_in];
        for j in 0..n_out {
            // min/max, not clamp: rounding must never make an empty or inverted range.
            let a = ((j as f64 * per_out) as usize).min(n_in - 1);
            let b = (((j + 1) as f64 * per_out) as usize).max(a + 1).min(n_in);
            pooled.push(row[a..b].iter().copied().fold(0.0, f64::max));
        }
    }
    let t0 = t_s.first().copied().unwrap_or(0.0);
    let t_out = (0..n_out).map(|j| t0 + j as f64 * per_out * dt_s).collect();
    (pooled, t_out)
}

/// Smallest 2^a·3^b·5^c >= n: sizes the FFT handles fastest.
fn next_smooth(n: usize) -> usize {
    let mut candidate = n.max(1);
    loop {
        let mut r = candidate;
        for p in [2, 3, 5] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        if r == 1 {
            return candidate;
        }
        candidate += 1;
    }
}

mod stream;
pub use stream::{StreamingScalogram, STREAM_BLOCK_SAMPLES};

#[cfg(test)]
mod tests;
