//! Driver profiles: pedal, brake, lever and paddle requests over time.

use crate::speed_trace::{piecewise, SpeedFollower, SpeedTrace};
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
    /// `[driver.speed_trace]`: a drive cycle followed by a PI driver, instead of `pedal` and
    /// `brake` (run it through [`Driver`], which closes the loop on the vehicle speed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_trace: Option<SpeedTrace>,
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
            speed_trace: None,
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
    /// With a speed trace: the trace's speed at this instant (km/h).
    pub target_km_h: Option<f64>,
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
        if let Some(trace) = &self.speed_trace {
            if !(self.pedal.is_empty() && self.brake.is_empty()) {
                return Err((
                    "driver.speed_trace".into(),
                    "a speed trace works the pedal and the brake itself: drop `pedal` and `brake`"
                        .into(),
                ));
            }
            trace.validate("driver.speed_trace")?;
        }
        Ok(())
    }

    /// The controls at `t` as the profile writes them (open loop). A speed trace closes the
    /// loop on the vehicle speed: use [`Driver`], which has its state.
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
            target_km_h: None,
        }
    }
}

/// The driver over one run: the profile, and the speed follower's state when it has a trace.
#[derive(Debug, Clone)]
pub struct Driver {
    profile: DriverProfile,
    follower: SpeedFollower,
}

impl Driver {
    pub fn new(profile: &DriverProfile) -> Driver {
        Driver {
            profile: profile.clone(),
            follower: SpeedFollower::default(),
        }
    }

    /// The controls at `t_s`, the car at `vehicle_speed_m_s` (what the driver sees before
    /// this tick's step). Call once per tick, in time order: a speed trace integrates.
    pub fn sample(&mut self, t_s: f64, vehicle_speed_m_s: f64) -> DriverSample {
        let mut d = self.profile.sample(t_s);
        if let Some(trace) = &self.profile.speed_trace {
            let o = self.follower.step(trace, t_s, vehicle_speed_m_s * 3.6);
            d.pedal = o.pedal;
            d.brake = o.brake;
            d.target_km_h = Some(o.target_km_h);
        }
        d
    }

    pub fn profile(&self) -> &DriverProfile {
        &self.profile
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
