//! The Morlet scalogram of a signal too long to hold in memory: transformed block by block as
//! the samples arrive and max-pooled onto a fixed number of time columns, so that its memory
//! does not depend on the signal's length (a 1800 s drive cycle costs what a 10 s run-up does).
//!
//! Method:
//! - Blocks of [`STREAM_BLOCK_SAMPLES`] samples, each transformed with a margin on both sides
//!   taken from its neighbours: the widest wavelet's support (`PAD_SIGMAS` time-domain standard
//!   deviations of the lowest frequency), the same tolerance the whole-signal transform pads
//!   with. Before the first sample and after the last the margin is zeros, as there. Only the
//!   outputs over the block's own samples are kept.
//! - In each block every analysis frequency's band (`f·(1 ± 6/ω0)`) is moved to base band and
//!   inverse-transformed at 1.5 times its bandwidth (never below two outputs per column): moving a
//!   band multiplies the transform by a unit phasor, so the magnitudes are those of the
//!   full-rate transform at those instants, at a fraction of the cost.
//! - The magnitudes are max-pooled into the columns (short rattle impacts are never lost).
//! - Each block's mean is removed: inside the signal a constant changes only the DC bin, which no
//!   band contains; at the two ends it softens the step into the zero padding, as the global mean
//!   does in [`morlet_scalogram_with`].

use super::{
    morlet_response, next_smooth, validate_setup, MorletOptions, Scalogram, WaveletError,
    BAND_HALF_WIDTH_SIGMAS, PAD_SIGMAS, ROUND_OFF_FLOOR,
};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::PI;
use std::sync::Arc;

/// Samples transformed per block (at 10 kHz, 6.6 s): the working set is a few MB whatever
/// the signal's length.
pub const STREAM_BLOCK_SAMPLES: usize = 1 << 16;

/// Inverse-transform length over a band's width in bins.
const OVERSAMPLE: f64 = 1.5;

/// One analysis frequency: its band's first bin, the wavelet's weights over the band (with
/// the amplitude normalisation), and the inverse transform that brings it back.
struct Band {
    k_lo: usize,
    weights: Vec<f64>,
    inverse: Arc<dyn Fft<f64>>,
}

/// The forward transform and every band of one setup.
struct Bank {
    forward: Arc<dyn Fft<f64>>,
    bands: Vec<Band>,
}

/// A Morlet scalogram fed one sample at a time; see the module documentation.
pub struct StreamingScalogram {
    freqs_hz: Vec<f64>,
    omega0: f64,
    t_start_s: f64,
    column_s: f64,
    block: usize,
    margin: usize,
    /// The transforms and wavelet weights: the same for every signal of one setup, shared.
    bank: Arc<Bank>,
    /// The next block's window from its left margin: everything not yet transformed in full.
    pending: Vec<f64>,
    /// Zeros at the front of `pending` (the padding before the first sample).
    pad_front: usize,
    /// Index of the sample at the start of the next block's own part.
    core_start: u64,
    expected: u64,
    columns: usize,
    /// Row-major by frequency, `columns` per row.
    mag: Vec<f64>,
    abs_max: f64,
    first_bad: Option<(usize, f64)>,
    pushed: u64,
    spectrum: Vec<Complex64>,
    work: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl StreamingScalogram {
    /// For `expected_samples` samples at `fs_hz`, pooled onto `columns` time columns (the last
    /// ones stay off the result if fewer samples come). `options.output_rate_hz` is not used:
    /// the columns are the time grid.
    pub fn new(
        fs_hz: f64,
        freqs_hz: &[f64],
        options: &MorletOptions,
        expected_samples: u64,
        columns: usize,
    ) -> Result<StreamingScalogram, WaveletError> {
        validate_setup(fs_hz, freqs_hz, options)?;
        if expected_samples < 2 {
            return Err(WaveletError::SignalTooShort(expected_samples as usize));
        }
        let omega0 = options.omega0;
        let columns = columns.clamp(1, expected_samples as usize);
        let column_s = expected_samples as f64 / (columns as f64 * fs_hz);
        let sigma_t_max_s = omega0 / (2.0 * PI * freqs_hz[0]);
        let margin = (PAD_SIGMAS * sigma_t_max_s * fs_hz).ceil() as usize;
        let block = STREAM_BLOCK_SAMPLES.max(2 * margin);
        let n_fft = next_smooth(block + 2 * margin);
        let df_hz = fs_hz / n_fft as f64;
        let positive_bins = n_fft / 2 + 1;
        let mut planner = FftPlanner::<f64>::new();
        let forward = planner.plan_fft_forward(n_fft);
        let mut scratch_len = forward.get_inplace_scratch_len();
        let mut work_len = 0;
        let bands: Vec<Band> = freqs_hz
            .iter()
            .map(|&f| {
                let half = BAND_HALF_WIDTH_SIGMAS * f / omega0;
                let k_lo = (((f - half) / df_hz).floor().max(1.0)) as usize;
                let k_hi = (((f + half) / df_hz).ceil() as usize).min(positive_bins - 1);
                let width = k_hi + 1 - k_lo.min(k_hi);
                // Two outputs per column at least, so that no column is left without one.
                let per_column = 2.0 * n_fft as f64 / (column_s * fs_hz);
                let m = next_smooth((OVERSAMPLE * width as f64).max(per_column).ceil() as usize)
                    .clamp(2, n_fft);
                let gain = 2.0 / (morlet_response(f, f, omega0) * n_fft as f64);
                let weights = (k_lo..=k_hi)
                    .map(|k| gain * morlet_response(k as f64 * df_hz, f, omega0))
                    .collect();
                let inverse = planner.plan_fft_inverse(m);
                scratch_len = scratch_len.max(inverse.get_inplace_scratch_len());
                work_len = work_len.max(m);
                Band {
                    k_lo,
                    weights,
                    inverse,
                }
            })
            .collect();
        let mut pending = Vec::with_capacity(block + 2 * margin);
        pending.resize(margin, 0.0);
        Ok(StreamingScalogram {
            freqs_hz: freqs_hz.to_vec(),
            omega0,
            t_start_s: options.t_start_s,
            column_s,
            block,
            margin,
            bank: Arc::new(Bank { forward, bands }),
            pending,
            pad_front: margin,
            core_start: 0,
            expected: expected_samples,
            columns,
            mag: vec![0.0; freqs_hz.len() * columns],
            abs_max: 0.0,
            first_bad: None,
            pushed: 0,
            spectrum: vec![Complex64::new(0.0, 0.0); n_fft],
            work: vec![Complex64::new(0.0, 0.0); work_len],
            scratch: vec![Complex64::new(0.0, 0.0); scratch_len],
        })
    }

    /// A transform of another signal with the same setup, sharing the FFT plans and wavelet
    /// weights (most of the working set): the scalograms of several meshes of one run.
    pub fn sibling(&self) -> StreamingScalogram {
        let mut pending = Vec::with_capacity(self.pending.capacity());
        pending.resize(self.margin, 0.0);
        StreamingScalogram {
            freqs_hz: self.freqs_hz.clone(),
            bank: Arc::clone(&self.bank),
            pending,
            pad_front: self.margin,
            core_start: 0,
            mag: vec![0.0; self.mag.len()],
            abs_max: 0.0,
            first_bad: None,
            pushed: 0,
            spectrum: vec![Complex64::new(0.0, 0.0); self.spectrum.len()],
            work: vec![Complex64::new(0.0, 0.0); self.work.len()],
            scratch: vec![Complex64::new(0.0, 0.0); self.scratch.len()],
            ..*self
        }
    }

    /// The next sample. A sample that is not finite is counted as 0 and makes [`finish`]
    /// fail, naming it (the FFT would smear it over the whole block).
    ///
    /// [`finish`]: StreamingScalogram::finish
    pub fn push(&mut self, x: f64) {
        let x = if x.is_finite() {
            x
        } else {
            self.first_bad.get_or_insert((self.pushed as usize, x));
            0.0
        };
        self.pushed += 1;
        self.abs_max = self.abs_max.max(x.abs());
        self.pending.push(x);
        if self.pending.len() == self.block + 2 * self.margin {
            self.transform(self.block);
            self.advance();
        }
    }

    /// Bytes this transform holds, whatever the signal's length.
    pub fn working_set_bytes(&self) -> usize {
        let complex = std::mem::size_of::<Complex64>();
        let weights: usize = self.bank.bands.iter().map(|b| b.weights.len()).sum();
        8 * (self.pending.capacity() + self.mag.len() + weights)
            + complex * (self.spectrum.len() + self.work.len() + self.scratch.len())
    }

    /// Transforms what is left and gives the scalogram over the samples pushed.
    pub fn finish(mut self) -> Result<Scalogram, WaveletError> {
        if let Some((index, value)) = self.first_bad {
            return Err(WaveletError::NonFiniteSample { index, value });
        }
        if self.pushed < 2 {
            return Err(WaveletError::SignalTooShort(self.pushed as usize));
        }
        while self.pending.len() > self.margin {
            let own = (self.pending.len() - self.margin).min(self.block);
            self.transform(own);
            if own < self.block {
                break;
            }
            self.advance();
        }
        let used =
            ((self.pushed as f64 / self.column_s_samples()).ceil() as usize).clamp(1, self.columns);
        let floor = ROUND_OFF_FLOOR * self.abs_max;
        let mut mag = Vec::with_capacity(self.freqs_hz.len() * used);
        for row in self.mag.chunks(self.columns) {
            mag.extend(row[..used].iter().map(|&m| if m > floor { m } else { 0.0 }));
        }
        let t_s = (0..used)
            .map(|j| self.t_start_s + j as f64 * self.column_s)
            .collect();
        Ok(Scalogram {
            freqs_hz: self.freqs_hz,
            t_s,
            mag,
            omega0: self.omega0,
        })
    }

    fn column_s_samples(&self) -> f64 {
        self.expected as f64 / self.columns as f64
    }

    /// Drops the block just transformed, keeping the next block's left margin.
    fn advance(&mut self) {
        self.pending.drain(..self.block);
        self.pad_front = self.pad_front.saturating_sub(self.block);
        self.core_start += self.block as u64;
    }

    /// Transforms the window in `pending` (zeros beyond it) and pools the outputs over its
    /// first `own` samples after the left margin.
    fn transform(&mut self, own: usize) {
        let real = &self.pending[self.pad_front..];
        let mean = real.iter().sum::<f64>() / real.len().max(1) as f64;
        let zero = Complex64::new(0.0, 0.0);
        for (i, s) in self.spectrum.iter_mut().enumerate() {
            *s = match self.pending.get(i) {
                Some(&x) if i >= self.pad_front => Complex64::new(x - mean, 0.0),
                _ => zero,
            };
        }
        self.bank
            .forward
            .process_with_scratch(&mut self.spectrum, &mut self.scratch);
        let n_fft = self.spectrum.len() as f64;
        let per_column = self.column_s_samples();
        for (fi, band) in self.bank.bands.iter().enumerate() {
            let m = band.inverse.len();
            let work = &mut self.work[..m];
            work.iter_mut().for_each(|w| *w = zero);
            for (j, w) in band.weights.iter().enumerate() {
                work[j] = self.spectrum[band.k_lo + j] * *w;
            }
            band.inverse.process_with_scratch(work, &mut self.scratch);
            // Output j sits at window sample j·n_fft/m.
            let step = n_fft / m as f64;
            let j_lo = (self.margin as f64 / step).ceil() as usize;
            let j_hi = (((self.margin + own) as f64 / step).ceil() as usize).min(m);
            let row = &mut self.mag[fi * self.columns..(fi + 1) * self.columns];
            for (j, w) in work.iter().enumerate().take(j_hi).skip(j_lo) {
                let sample = self.core_start as f64 + j as f64 * step - self.margin as f64;
                let col = ((sample / per_column) as usize).min(self.columns - 1);
                row[col] = row[col].max(w.norm());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{log_spaced_hz, morlet_scalogram_with};
    use super::*;

    const FS_HZ: f64 = 10_000.0;

    /// A drifting offset, a steady 300 Hz tone, a 1.2 kHz burst and single impacts: what a
    /// mesh's relative motion looks like, over more than two blocks.
    fn signal(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let t = i as f64 / FS_HZ;
                let burst = if (7.0..8.5).contains(&t) { 2.0 } else { 0.0 };
                let impact = if i % 23_456 == 0 { 5.0 } else { 0.0 };
                0.5 * t
                    + (2.0 * PI * 300.0 * t).sin()
                    + burst * (2.0 * PI * 1200.0 * t).sin()
                    + impact
            })
            .collect()
    }

    /// The largest difference between the streamed and the whole-signal scalogram of `x`, as
    /// a share of the whole one's peak, over `(worst_anywhere, worst_near_a_block_edge)`;
    /// three edge-effect widths from the signal's two ends left out (the whole transform's
    /// own zero padding is there).
    fn streamed_vs_whole(x: &[f64]) -> (f64, f64) {
        let freqs = log_spaced_hz(20.0, 3000.0, 40);
        let opts = MorletOptions {
            omega0: 6.0,
            output_rate_hz: Some(200.0),
            t_start_s: 0.0,
        };
        let columns = x.len() / 50;
        let whole = morlet_scalogram_with(x, FS_HZ, &freqs, &opts).expect("whole");
        let mut s =
            StreamingScalogram::new(FS_HZ, &freqs, &opts, x.len() as u64, columns).expect("setup");
        x.iter().for_each(|&v| s.push(v));
        let streamed = s.finish().expect("streamed");
        assert_eq!(streamed.n_times(), columns);
        assert_eq!(whole.n_times(), columns, "the same 5 ms grid");
        // The whole-signal transform pools from its own grid, whose samples straddle the
        // column edges by up to one of its steps: each side must reach the other's value
        // within one column.
        let peak = whole.max_magnitude();
        let near = |s: &Scalogram, fi: usize, ti: usize| {
            (ti - 1..=ti + 1)
                .filter_map(|j| s.magnitude(fi, j))
                .fold(0.0, f64::max)
        };
        let end_s = x.len() as f64 / FS_HZ;
        let block_s = STREAM_BLOCK_SAMPLES as f64 / FS_HZ;
        let (mut worst, mut worst_edge) = (0.0f64, 0.0f64);
        for fi in 0..freqs.len() {
            let edge = whole.edge_effect_s(fi).expect("freq") * 3.0;
            for ti in 1..columns - 1 {
                let t = whole.t_s()[ti];
                if t < edge || t > end_s - edge - 0.005 {
                    continue;
                }
                let a = whole.magnitude(fi, ti).expect("in");
                let b = streamed.magnitude(fi, ti).expect("in");
                let short = (a - near(&streamed, fi, ti)).max(b - near(&whole, fi, ti)) / peak;
                worst = worst.max(short);
                let from_block_edge = (t / block_s - (t / block_s).round()).abs() * block_s;
                if from_block_edge < edge {
                    worst_edge = worst_edge.max(short);
                }
            }
        }
        (worst, worst_edge)
    }

    #[test]
    fn block_edges_leak_nothing_under_a_steep_drift_and_level_steps() {
        // What a loaded mesh's displacement can do over a drive cycle: a drift that moves the
        // block means far apart, level steps at shifts (one right at a block edge), over a
        // small tone: the worst case for the per-block mean removal and the margins.
        let edge_t = STREAM_BLOCK_SAMPLES as f64 / FS_HZ;
        let x: Vec<f64> = (0..200_000)
            .map(|i| {
                let t = i as f64 / FS_HZ;
                let steps = [3.0, edge_t, 11.0].iter().filter(|&&ts| t >= ts).count() as f64;
                8.0 * t + 20.0 * steps + 0.5 * (2.0 * PI * 300.0 * t).sin()
            })
            .collect();
        let (worst, worst_edge) = streamed_vs_whole(&x);
        assert!(
            worst < 0.02 && worst_edge < 0.02,
            "largest difference {worst} of the peak, {worst_edge} near a block edge"
        );
    }

    #[test]
    fn streamed_scalogram_matches_the_whole_signal_transform() {
        let (worst, worst_edge) = streamed_vs_whole(&signal(150_000));
        assert!(
            worst < 0.02,
            "largest difference {worst} of the peak ({worst_edge} near a block edge)"
        );
    }

    #[test]
    fn memory_and_columns_do_not_grow_with_the_signal() {
        let freqs = log_spaced_hz(20.0, 3000.0, 72);
        let opts = MorletOptions::default();
        let mut s = StreamingScalogram::new(FS_HZ, &freqs, &opts, 400_000, 500).expect("setup");
        let before = s.working_set_bytes();
        for i in 0..400_000 {
            s.push((i as f64 * 0.1).sin());
        }
        assert_eq!(s.working_set_bytes(), before, "no growth while streaming");
        assert!(before < 16 << 20, "{before} B");
        let sc = s.finish().expect("ok");
        assert_eq!((sc.n_times(), sc.n_freqs()), (500, 72));
        assert!((sc.t_s()[1] - 0.08).abs() < 1e-12, "40 s over 500 columns");
    }

    #[test]
    fn a_sibling_shares_the_setup_and_gives_the_same_transform() {
        let freqs = log_spaced_hz(20.0, 3000.0, 24);
        let opts = MorletOptions::default();
        let x = signal(80_000);
        let mut a = StreamingScalogram::new(FS_HZ, &freqs, &opts, 80_000, 400).expect("setup");
        // The sibling is made after `a` has started: it must not inherit its state.
        a.push(x[0]);
        let mut b = a.sibling();
        x[1..].iter().for_each(|&v| a.push(v));
        x.iter().for_each(|&v| b.push(v));
        assert_eq!(a.finish().expect("a"), b.finish().expect("b"));
    }

    #[test]
    fn a_short_signal_keeps_only_its_columns_and_a_bad_sample_is_named() {
        let freqs = log_spaced_hz(50.0, 500.0, 8);
        let opts = MorletOptions::default();
        let mut s = StreamingScalogram::new(FS_HZ, &freqs, &opts, 10_000, 100).expect("setup");
        (0..5_000).for_each(|i| s.push((i as f64 * 0.2).sin()));
        assert_eq!(
            s.finish().expect("ok").n_times(),
            50,
            "half the samples, half the columns"
        );
        let mut s = StreamingScalogram::new(FS_HZ, &freqs, &opts, 10_000, 100).expect("setup");
        (0..100).for_each(|i| s.push(if i == 42 { f64::NAN } else { 0.0 }));
        assert!(matches!(
            s.finish(),
            Err(WaveletError::NonFiniteSample { index: 42, .. })
        ));
        assert!(StreamingScalogram::new(FS_HZ, &freqs, &opts, 1, 1).is_err());
    }
}
