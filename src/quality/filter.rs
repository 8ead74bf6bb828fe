//! Second-order sections (biquads) from analog prototypes by the bilinear transform, and a
//! zero-phase (forward-backward) run over a block of samples. Hand-written rather than taken
//! from the `biquad` crate: the ISO 2631-1 weighting needs arbitrary analog sections (its
//! acceleration-velocity transition), not only the audio cookbook's types, and the whole is a
//! dozen lines of arithmetic.

use std::f64::consts::{PI, SQRT_2};

/// One digital section y = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) x, with its
/// state (transposed direct form II).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    s: [f64; 2],
}

impl Biquad {
    /// The analog section (n0 + n1 s + n2 s^2) / (d0 + d1 s + d2 s^2) at tick `dt_s`,
    /// prewarped so that the digital response matches the analog one at `f_warp_hz`.
    pub fn from_analog(n: [f64; 3], d: [f64; 3], f_warp_hz: f64, dt_s: f64) -> Biquad {
        let w = 2.0 * PI * f_warp_hz;
        let k = w / (w * dt_s / 2.0).tan();
        let k2 = k * k;
        let z = |c: [f64; 3]| {
            [
                c[0] + c[1] * k + c[2] * k2,
                2.0 * c[0] - 2.0 * c[2] * k2,
                c[0] - c[1] * k + c[2] * k2,
            ]
        };
        let (nb, da) = (z(n), z(d));
        Biquad {
            b: [nb[0] / da[0], nb[1] / da[0], nb[2] / da[0]],
            a: [da[1] / da[0], da[2] / da[0]],
            s: [0.0; 2],
        }
    }

    /// 2nd-order Butterworth low-pass at `f_hz`.
    pub fn lowpass(f_hz: f64, dt_s: f64) -> Biquad {
        Biquad::butterworth(f_hz, dt_s, false)
    }

    /// 2nd-order Butterworth high-pass at `f_hz`.
    pub fn highpass(f_hz: f64, dt_s: f64) -> Biquad {
        Biquad::butterworth(f_hz, dt_s, true)
    }

    /// Butterworth (Q = 1/sqrt 2) low- or high-pass section at `f_hz`.
    fn butterworth(f_hz: f64, dt_s: f64, high: bool) -> Biquad {
        let w = 2.0 * PI * f_hz;
        let d = [w * w, SQRT_2 * w, 1.0];
        let n = if high {
            [0.0, 0.0, 1.0]
        } else {
            [w * w, 0.0, 0.0]
        };
        Biquad::from_analog(n, d, f_hz, dt_s)
    }

    /// One sample through the section.
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.s[0];
        self.s[0] = self.b[1] * x - self.a[0] * y + self.s[1];
        self.s[1] = self.b[2] * x - self.a[1] * y;
        y
    }

    /// The same section with its state cleared.
    pub fn cleared(&self) -> Biquad {
        Biquad {
            s: [0.0; 2],
            ..*self
        }
    }
}

/// Sections in series.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cascade(pub Vec<Biquad>);

impl Cascade {
    /// 2nd-order Butterworth high-pass at `band_hz[0]` then low-pass at `band_hz[1]`.
    pub fn band_pass(band_hz: [f64; 2], dt_s: f64) -> Cascade {
        Cascade(vec![
            Biquad::highpass(band_hz[0], dt_s),
            Biquad::lowpass(band_hz[1], dt_s),
        ])
    }

    /// ISO 2631-1 frequency weighting Wd (horizontal acceleration, seated): band limits
    /// 0.4 Hz and 100 Hz (2nd-order Butterworth), acceleration-velocity transition
    /// (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2) with f3 = f4 = 2 Hz, Q4 = 0.63; no upward step.
    pub fn iso2631_wd(dt_s: f64) -> Cascade {
        let (w3, w4, q4) = (2.0 * PI * 2.0, 2.0 * PI * 2.0, 0.63);
        Cascade(vec![
            Biquad::highpass(0.4, dt_s),
            Biquad::lowpass(100.0_f64.min(0.4 / dt_s), dt_s),
            Biquad::from_analog(
                [1.0, 1.0 / w3, 0.0],
                [1.0, 1.0 / (q4 * w4), 1.0 / (w4 * w4)],
                2.0,
                dt_s,
            ),
        ])
    }

    pub fn step(&mut self, x: f64) -> f64 {
        self.0.iter_mut().fold(x, |v, s| s.step(v))
    }

    fn cleared(&self) -> Cascade {
        Cascade(self.0.iter().map(Biquad::cleared).collect())
    }

    /// Zero-phase run over `x` (forward, then backward: the squared magnitude, no delay).
    /// The block is extended at both ends by `pad` samples of its odd reflection
    /// (2 x[0] − x[i]), so that a block that is a ramp continues as the same ramp and the
    /// filters settle before the first real sample; the first value is taken off first.
    pub fn filtfilt(&self, x: &[f64], pad: usize) -> Vec<f64> {
        let n = x.len();
        if n == 0 {
            return Vec::new();
        }
        let pad = pad.min(n - 1);
        let x0 = x[0];
        let xn = x[n - 1];
        let mut ext: Vec<f64> = Vec::with_capacity(n + 2 * pad);
        ext.extend((1..=pad).rev().map(|i| x0 - x[i]));
        ext.extend(x.iter().map(|v| v - x0));
        ext.extend((1..=pad).map(|i| 2.0 * xn - x[n - 1 - i] - x0));
        let mut f = self.cleared();
        for v in ext.iter_mut() {
            *v = f.step(*v);
        }
        let mut f = self.cleared();
        for v in ext.iter_mut().rev() {
            *v = f.step(*v);
        }
        ext.drain(..pad);
        ext.truncate(n);
        ext
    }
}
