//! A driver that follows a speed trace (a drive cycle): `[t_s, km/h]` points, linear between
//! them, and a PI controller on the vehicle speed that works the pedal and the brake.
//!
//! ```toml
//! [driver.speed_trace]
//! points = [[0.0, 0.0], [11.0, 0.0], [12.0, 0.2], ...]   # [t_s, km/h]
//! kp_per_km_h = 0.05        # pedal (or brake) per km/h of speed error
//! ki_per_km_h_s = 0.01      # per km/h s of integrated error
//! preview_s = 1.0           # the driver steers toward the trace this far ahead
//! standstill_brake = 0.3    # brake held while the trace and the car stand still
//! ```
//!
//! The command u = kp e + ki ∫e (e = target at t + preview − vehicle speed, km/h) is the
//! pedal when positive and the brake when negative. The integral stops while u is saturated
//! in the direction of e (anti-windup) and is reset at a standstill, so that each launch
//! starts from the same state.

use serde::{Deserialize, Serialize};

/// Below this target and vehicle speed (km/h) the car counts as standing.
const STANDSTILL_KM_H: f64 = 0.5;

/// `[driver.speed_trace]` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedTrace {
    /// `[t_s, km/h]`, times not decreasing; held before the first and after the last point.
    pub points: Vec<[f64; 2]>,
    pub kp_per_km_h: f64,
    pub ki_per_km_h_s: f64,
    /// How far ahead on the trace the driver aims (s), for the drivetrain's lag.
    #[serde(default)]
    pub preview_s: f64,
    /// Brake (0..1) held at a standstill.
    pub standstill_brake: f64,
    /// Most pedal the driver applies (0..1).
    #[serde(default = "full_pedal")]
    pub pedal_max: f64,
    /// Tracking tolerance the run reports against (km/h, default 2: the usual drive-cycle
    /// speed band).
    #[serde(default = "default_tolerance")]
    pub tolerance_km_h: f64,
}

fn full_pedal() -> f64 {
    1.0
}

fn default_tolerance() -> f64 {
    2.0
}

/// Linear interpolation of `[t, v]` points, held before the first and after the last.
pub(crate) fn piecewise(points: &[[f64; 2]], t: f64) -> f64 {
    match points {
        [] => 0.0,
        [first, ..] if t <= first[0] => first[1],
        _ => {
            // The first point at or after t (points are sorted by time).
            let i = points.partition_point(|p| p[0] < t);
            if i >= points.len() {
                return points[points.len() - 1][1];
            }
            let ([t0, v0], [t1, v1]) = (points[i - 1], points[i]);
            if t1 > t0 {
                v0 + (v1 - v0) * (t - t0) / (t1 - t0)
            } else {
                v1
            }
        }
    }
}

impl SpeedTrace {
    pub fn validate(&self, at: &str) -> Result<(), (String, String)> {
        if self.points.is_empty() {
            return Err((
                format!("{at}.points"),
                "needs at least one [t_s, km/h] point".into(),
            ));
        }
        for (i, [t, v]) in self.points.iter().enumerate() {
            if !t.is_finite() || *t < 0.0 || (i > 0 && *t < self.points[i - 1][0]) {
                return Err((
                    format!("{at}.points[{i}]"),
                    format!("times must be finite, >= 0 s and not decreasing, got {t}"),
                ));
            }
            if !(v.is_finite() && (0.0..=400.0).contains(v)) {
                return Err((
                    format!("{at}.points[{i}]"),
                    format!("speed must be within 0..400 km/h, got {v}"),
                ));
            }
        }
        let checks = [
            ("kp_per_km_h", self.kp_per_km_h, 0.0, 10.0),
            ("ki_per_km_h_s", self.ki_per_km_h_s, 0.0, 10.0),
            ("preview_s", self.preview_s, 0.0, 10.0),
            ("standstill_brake", self.standstill_brake, 0.0, 1.0),
            ("pedal_max", self.pedal_max, 0.0, 1.0),
            ("tolerance_km_h", self.tolerance_km_h, 0.0, 100.0),
        ];
        for (key, v, lo, hi) in checks {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err((
                    format!("{at}.{key}"),
                    format!("must be within {lo}..{hi}, got {v}"),
                ));
            }
        }
        if self.kp_per_km_h == 0.0 && self.ki_per_km_h_s == 0.0 {
            return Err((
                format!("{at}.kp_per_km_h"),
                "kp and ki are both 0: the driver would never press".into(),
            ));
        }
        Ok(())
    }

    /// The trace's speed at `t` (km/h).
    pub fn target_km_h(&self, t: f64) -> f64 {
        piecewise(&self.points, t)
    }

    /// Time of the last point (s).
    pub fn end_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p[0])
    }
}

/// The PI driver's state between ticks.
#[derive(Debug, Clone, Default)]
pub struct SpeedFollower {
    integral_km_h_s: f64,
    last_t_s: Option<f64>,
}

/// What the follower applies at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FollowerOutput {
    pub pedal: f64,
    pub brake: f64,
    /// The trace's speed at this instant (not the previewed one), km/h.
    pub target_km_h: f64,
}

impl SpeedFollower {
    /// Pedal and brake at `t_s` for the vehicle at `vehicle_speed_km_h`.
    pub fn step(
        &mut self,
        trace: &SpeedTrace,
        t_s: f64,
        vehicle_speed_km_h: f64,
    ) -> FollowerOutput {
        let dt = self.last_t_s.map_or(0.0, |t0| (t_s - t0).max(0.0));
        self.last_t_s = Some(t_s);
        let target_now = trace.target_km_h(t_s);
        let target = trace.target_km_h(t_s + trace.preview_s);
        if target_now < STANDSTILL_KM_H
            && target < STANDSTILL_KM_H
            && vehicle_speed_km_h < STANDSTILL_KM_H
        {
            self.integral_km_h_s = 0.0;
            return FollowerOutput {
                pedal: 0.0,
                brake: trace.standstill_brake,
                target_km_h: target_now,
            };
        }
        let e = target - vehicle_speed_km_h;
        let p = trace.kp_per_km_h * e;
        let u_free = p + trace.ki_per_km_h_s * self.integral_km_h_s;
        let saturated_up = u_free >= trace.pedal_max && e > 0.0;
        let saturated_down = u_free <= -1.0 && e < 0.0;
        if !(saturated_up || saturated_down) {
            self.integral_km_h_s += e * dt;
        }
        let u = p + trace.ki_per_km_h_s * self.integral_km_h_s;
        FollowerOutput {
            pedal: u.clamp(0.0, trace.pedal_max),
            brake: (-u).clamp(0.0, 1.0),
            target_km_h: target_now,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace() -> SpeedTrace {
        SpeedTrace {
            points: vec![
                [0.0, 0.0],
                [2.0, 0.0],
                [12.0, 50.0],
                [20.0, 50.0],
                [30.0, 0.0],
            ],
            kp_per_km_h: 0.1,
            ki_per_km_h_s: 0.05,
            preview_s: 0.5,
            standstill_brake: 0.3,
            pedal_max: 1.0,
            tolerance_km_h: 2.0,
        }
    }

    #[test]
    fn target_interpolates_and_holds() {
        let t = trace();
        assert_eq!(t.target_km_h(-1.0), 0.0);
        assert!((t.target_km_h(7.0) - 25.0).abs() < 1e-12);
        assert_eq!(t.target_km_h(99.0), 0.0);
        assert_eq!(t.end_s(), 30.0);
    }

    /// A point mass with a drag: the follower tracks the ramp within a few km/h and brakes
    /// on the way down.
    #[test]
    fn follower_tracks_a_ramp_on_a_simple_car() {
        let t = trace();
        let mut f = SpeedFollower::default();
        let (mut v, dt) = (0.0f64, 0.01);
        let mut worst: f64 = 0.0;
        let mut braked = false;
        for k in 0..3000 {
            let time = k as f64 * dt;
            let o = f.step(&t, time, v);
            // 3 m/s^2 at full pedal, 8 m/s^2 at full brake, a little drag (km/h per s).
            let a_km_h_s = 3.6 * (3.0 * o.pedal - 8.0 * o.brake * v.clamp(0.0, 1.0)) - 0.01 * v;
            v = (v + a_km_h_s * dt).max(0.0);
            if time > 4.0 {
                worst = worst.max((o.target_km_h - v).abs());
            }
            braked |= o.brake > 0.0 && time > 20.0;
            assert!(o.pedal == 0.0 || o.brake == 0.0, "never both");
        }
        assert!(worst < 4.0, "worst tracking error {worst} km/h");
        assert!(braked && v < 1.0, "stops at the end: {v}");
    }

    #[test]
    fn standstill_holds_the_brake() {
        let t = trace();
        let mut f = SpeedFollower::default();
        let o = f.step(&t, 0.2, 0.0);
        assert_eq!((o.pedal, o.brake), (0.0, 0.3));
    }

    #[test]
    fn bad_traces_are_refused() {
        let mut t = trace();
        t.points[2][0] = 1.0;
        assert_eq!(
            t.validate("driver.speed_trace").unwrap_err().0,
            "driver.speed_trace.points[2]"
        );
        let mut t = trace();
        t.standstill_brake = 2.0;
        assert!(t.validate("x").is_err());
        let mut t = trace();
        t.points.clear();
        assert!(t.validate("x").is_err());
    }
}
