//! RMS of a signal in a band, zero-phase, with bounded memory: the samples are kept in blocks
//! of at most `block` samples; a full block is filtered forward and backward, its squares are
//! summed except at the ends the next block overlaps, and only that overlap is kept. A phase
//! or shift of any length thus holds at most one block (a few 100 kB) per shaft.

use super::filter::Cascade;

/// Zero-phase band RMS of one signal over a stretch of ticks.
#[derive(Debug, Clone)]
pub struct BandRms {
    filter: Cascade,
    /// Samples of the filters' settling: padding at the ends, overlap between blocks.
    settle: usize,
    block: usize,
    buf: Vec<f64>,
    /// Samples at the front of `buf` already counted (the overlap with the previous block).
    counted: usize,
    sum2: f64,
    n: u64,
}

/// Samples per block at most (at 10 kHz, 3.3 s).
const BLOCK: usize = 1 << 15;

impl BandRms {
    /// Band `band_hz` at tick `dt_s`; the filters settle in 5 periods of the low edge.
    pub fn new(band_hz: [f64; 2], dt_s: f64) -> BandRms {
        let settle = ((5.0 / band_hz[0]) / dt_s).ceil() as usize;
        BandRms {
            filter: Cascade::band_pass(band_hz, dt_s),
            settle,
            block: BLOCK.max(4 * settle),
            buf: Vec::new(),
            counted: 0,
            sum2: 0.0,
            n: 0,
        }
    }

    /// Empty again, for the next stretch (the allocation is kept).
    pub fn reset(&mut self) {
        self.buf.clear();
        self.counted = 0;
        self.sum2 = 0.0;
        self.n = 0;
    }

    pub fn push(&mut self, x: f64) {
        self.buf.push(x);
        if self.buf.len() >= self.block {
            self.flush(false);
        }
    }

    fn flush(&mut self, last: bool) {
        let len = self.buf.len();
        if len <= self.counted {
            return;
        }
        let y = self.filter.filtfilt(&self.buf, self.settle);
        let end = if last { len } else { len - self.settle };
        for v in &y[self.counted..end] {
            self.sum2 += v * v;
            self.n += 1;
        }
        if !last {
            self.buf.drain(..len - 2 * self.settle);
            self.counted = self.settle;
        }
    }

    /// The RMS of the band-passed signal over everything pushed (0 when nothing was).
    pub fn rms(&mut self) -> f64 {
        self.flush(true);
        let r = if self.n > 0 {
            (self.sum2 / self.n as f64).sqrt()
        } else {
            0.0
        };
        self.buf.clear();
        self.counted = 0;
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const DT: f64 = 1e-4;
    const BAND: [f64; 2] = [20.0, 250.0];

    fn rms_of(f: impl Fn(f64) -> f64, n: usize) -> f64 {
        let mut b = BandRms::new(BAND, DT);
        for k in 0..n {
            b.push(f(k as f64 * DT));
        }
        b.rms()
    }

    #[test]
    fn a_pure_speed_ramp_has_no_oscillation() {
        // 300 rad/s over 0.5 s: a synchronisation's ramp, far steeper than the real ones.
        let r = rms_of(|t| 100.0 + 600.0 * t, 5000);
        assert!(r < 1e-6, "ramp gives {r} rad/s");
        // Against the old 20 ms-trend deviation, which gives slope x tau = 12 rad/s here.
    }

    #[test]
    fn a_sine_in_band_gives_its_rms_on_a_ramp_too() {
        let (a, f) = (3.0, 80.0);
        let r = rms_of(|t| 100.0 + 600.0 * t + a * (2.0 * PI * f * t).sin(), 5000);
        let want = a / 2f64.sqrt();
        // The band-pass passes 80 Hz at |H|^2 = 0.99 (each edge 2nd order, run twice).
        assert!((r / want - 1.0).abs() < 0.05, "{r} against {want}");
    }

    #[test]
    fn out_of_band_sines_are_rejected() {
        let low = rms_of(|t| 5.0 * (2.0 * PI * 2.0 * t).sin(), 20000);
        let high = rms_of(|t| 5.0 * (2.0 * PI * 2000.0 * t).sin(), 20000);
        assert!(low < 0.05 * 5.0 / 2f64.sqrt(), "2 Hz: {low}");
        // 2 kHz leaks at the block's ends only: the odd reflection of a sine that ends off
        // zero shifts its mean there (inside, 1.4e-4 of it passes); over 2 s about 6 %.
        assert!(high < 0.1 * 5.0 / 2f64.sqrt(), "2 kHz: {high}");
    }

    #[test]
    fn blocks_give_the_same_rms_as_one_long_pass() {
        // 8 s at 10 kHz: three blocks; the sine's RMS must come out as with no blocks.
        let (a, f) = (2.0, 60.0);
        let r = rms_of(|t| a * (2.0 * PI * f * t).sin() + 40.0 * t, 80_000);
        let want = a / 2f64.sqrt();
        assert!((r / want - 1.0).abs() < 0.02, "{r} against {want}");
    }
}
