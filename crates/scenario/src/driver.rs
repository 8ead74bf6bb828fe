//! Driver profiles: pedal, brake, lever and paddle requests over time.

use dct_tcu::DriverLever;
use serde::{Deserialize, Serialize};

/// The driver as the scenario describes it. Pedal and brake are piecewise linear between
/// `[t_s, value]` points (held before the first and after the last); the lever steps at its
/// points; each paddle press is held for `paddle_hold_s`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverProfile {
    #[serde(default)]
    pub pedal: Vec<[f64; 2]>,
    #[serde(default)]
    pub brake: Vec<[f64; 2]>,
    #[serde(default)]
    pub lever: Vec<(f64, DriverLever)>,
    #[serde(default)]
    pub paddle_up_s: Vec<f64>,
    #[serde(default)]
    pub paddle_down_s: Vec<f64>,
    #[serde(default = "default_hold")]
    pub paddle_hold_s: f64,
}

fn default_hold() -> f64 {
    0.1
}

impl Default for DriverProfile {
    fn default() -> Self {
        DriverProfile {
            pedal: vec![],
            brake: vec![],
            lever: vec![],
            paddle_up_s: vec![],
            paddle_down_s: vec![],
            paddle_hold_s: default_hold(),
        }
    }
}

/// The driver's controls at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriverSample {
    pub pedal: f64,
    pub brake: f64,
    pub lever: DriverLever,
    pub paddle_up: bool,
    pub paddle_down: bool,
}

fn piecewise(points: &[[f64; 2]], t: f64) -> f64 {
    match points {
        [] => 0.0,
        [first, ..] if t <= first[0] => first[1],
        _ => {
            for w in points.windows(2) {
                let ([t0, v0], [t1, v1]) = (w[0], w[1]);
                if t <= t1 {
                    return if t1 > t0 {
                        v0 + (v1 - v0) * (t - t0) / (t1 - t0)
                    } else {
                        v1
                    };
                }
            }
            points[points.len() - 1][1]
        }
    }
}

impl DriverProfile {
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (name, pts) in [("pedal", &self.pedal), ("brake", &self.brake)] {
            for (i, [t, v]) in pts.iter().enumerate() {
                if !t.is_finite() || *t < 0.0 {
                    return Err((
                        format!("driver.{name}[{i}]"),
                        format!("time must be >= 0 s, got {t}"),
                    ));
                }
                if !(0.0..=1.0).contains(v) {
                    return Err((
                        format!("driver.{name}[{i}]"),
                        format!("value must be within 0..1, got {v}"),
                    ));
                }
                if i > 0 && *t < pts[i - 1][0] {
                    return Err((
                        format!("driver.{name}[{i}]"),
                        "times must not decrease".into(),
                    ));
                }
            }
        }
        for (i, w) in self.lever.windows(2).enumerate() {
            if w[1].0 < w[0].0 {
                return Err((
                    format!("driver.lever[{}]", i + 1),
                    "times must not decrease".into(),
                ));
            }
        }
        if self.paddle_hold_s.is_nan() || self.paddle_hold_s <= 0.0 {
            return Err(("driver.paddle_hold_s".into(), "must be positive".into()));
        }
        Ok(())
    }

    pub fn sample(&self, t: f64) -> DriverSample {
        let lever = self
            .lever
            .iter()
            .rev()
            .find(|(t0, _)| *t0 <= t)
            .map(|(_, l)| *l)
            .unwrap_or(DriverLever::Drive);
        let pressed = |times: &[f64]| {
            times
                .iter()
                .any(|&t0| t >= t0 && t < t0 + self.paddle_hold_s)
        };
        DriverSample {
            pedal: piecewise(&self.pedal, t),
            brake: piecewise(&self.brake, t),
            lever,
            paddle_up: pressed(&self.paddle_up_s),
            paddle_down: pressed(&self.paddle_down_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pedal_interpolates_and_holds() {
        let d = DriverProfile {
            pedal: vec![[1.0, 0.0], [3.0, 1.0]],
            ..Default::default()
        };
        assert_eq!(d.sample(0.0).pedal, 0.0);
        assert!((d.sample(2.0).pedal - 0.5).abs() < 1e-12);
        assert_eq!(d.sample(9.0).pedal, 1.0);
    }

    #[test]
    fn lever_steps_and_paddles_pulse() {
        let d = DriverProfile {
            lever: vec![(0.0, DriverLever::Neutral), (1.0, DriverLever::Manual)],
            paddle_up_s: vec![2.0],
            paddle_hold_s: 0.1,
            ..Default::default()
        };
        assert_eq!(d.sample(0.5).lever, DriverLever::Neutral);
        assert_eq!(d.sample(1.5).lever, DriverLever::Manual);
        assert!(d.sample(2.05).paddle_up && !d.sample(2.2).paddle_up);
    }

    #[test]
    fn bad_profiles_are_refused() {
        let d = DriverProfile {
            pedal: vec![[0.0, 1.5]],
            paddle_hold_s: 0.1,
            ..Default::default()
        };
        assert_eq!(d.validate().unwrap_err().0, "driver.pedal[0]");
        let d = DriverProfile {
            pedal: vec![[2.0, 0.5], [1.0, 0.5]],
            paddle_hold_s: 0.1,
            ..Default::default()
        };
        assert!(d.validate().is_err());
    }
}
