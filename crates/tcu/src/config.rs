//! TCU calibration, as data (`bench-configs/tcu_reference.toml`).

use serde::{Deserialize, Serialize};

/// When the next gear is pre-selected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ShiftStrategy {
    /// Just before each upshift (paper case a).
    #[serde(rename = "a")]
    PreselectBeforeShift,
    /// As soon as the previous shift's clutch engagement has ended (paper case b).
    #[serde(rename = "b")]
    PreselectAfterEngagement,
}

/// A number for every shift, or a list of 5 (checked by `validate`).
fn one_or_five<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(f64),
        Many(Vec<f64>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(x) => vec![x; 5],
        OneOrMany::Many(v) => v,
    })
}

/// Calibration of the reference TCU.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TcuConfig {
    pub strategy: ShiftStrategy,
    /// Highest gear the TCU uses (1..=6).
    pub top_gear: u8,
    /// Overall ratio input shaft speed / output (differential) speed of each gear 1..6: the TCU's
    /// knowledge of the box, used for plausibility and kickdown decisions.
    pub gear_ratios: Vec<f64>,
    /// Upshift from gear i+1 at this engine speed, at full pedal (rpm); 5 entries for 1->2..5->6.
    pub upshift_rpm_full_pedal: Vec<f64>,
    /// Upshift engine speeds at light pedal (rpm), interpolated with the pedal.
    pub upshift_rpm_light_pedal: Vec<f64>,
    /// Downshift from gear i+2 to i+1 below this engine speed (rpm); 5 entries for 2->1..6->5.
    pub downshift_rpm: Vec<f64>,
    /// Strategy (a): start pre-selecting when the engine is predicted to reach the upshift speed
    /// within this time, so that the crossing can begin at the upshift speed (s). One number for
    /// every upshift, or 5 entries for 1->2..5->6 (the synchronisation time differs per gear).
    #[serde(deserialize_with = "one_or_five")]
    pub preselect_lead_s: Vec<f64>,
    /// Time constant of the engine-acceleration estimate behind that prediction (s).
    pub acceleration_filter_s: f64,
    /// Pedal above which a kickdown (one gear down) is requested when the engine has room.
    pub kickdown_pedal: f64,
    /// After a kickdown, the engine speed in the lower gear must stay below this (rpm).
    pub kickdown_max_rpm: f64,
    /// Fork force while synchronising and holding a gear (N).
    pub fork_force_n: f64,
    /// Clamp force of a closed clutch (N).
    pub clutch_closed_force_n: f64,
    /// Linear clutch crossing (torque phase) duration (s): the engine torque is handed from the
    /// off-going to the oncoming clutch along a linear ramp.
    pub crossing_time_s: f64,
    /// The off-going clutch is clamped this much above the torque it still has to carry, so it
    /// stays stuck until released (no flare) but lets go as the oncoming one takes over (no tie-up).
    pub crossing_hold_margin: f64,
    /// Inertia phase: give up and flag a fault after this long (s).
    pub inertia_phase_timeout_s: f64,
    /// Pre-selection: give up and flag a fault after this long (s).
    pub preselect_timeout_s: f64,
    /// Slip below which a clutch counts as locked (rad/s).
    pub lock_slip_rad_s: f64,
    /// Engine torque reduction during the inertia phase of an upshift (N m).
    pub inertia_torque_reduction_nm: f64,
    /// Launch: engine speed held while the clutch slips, at full pedal (rpm).
    pub launch_engine_speed_rpm: f64,
    /// Launch engine speed at zero pedal (rpm): the engine near idle.
    pub launch_min_engine_speed_rpm: f64,
    /// Launch controller: clamp force per rad/s of engine speed error (N s/rad).
    pub launch_gain_n_s_rad: f64,
    /// Estimated clutch torque per newton of clamp force (N m/N): μ N R_m of the calibration.
    pub clutch_torque_per_n_nm: f64,
    /// Below this vehicle speed with the pedal released the clutch opens (m/s).
    pub stop_speed_m_s: f64,
    /// Pedal below which the driver is taken to be off the accelerator.
    pub pedal_released: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("key `{key}`: {message}")]
pub struct TcuConfigError {
    pub key: String,
    pub message: String,
}

/// A broken key of the calibration (its name within the TCU section) and what is wrong.
type KeyError = (&'static str, String);

impl TcuConfig {
    /// Checks every key; errors name the key under `at` (the section the calibration is in).
    pub fn validate(&self, at: &str) -> Result<(), TcuConfigError> {
        self.validate_gears()
            .and_then(|()| self.validate_shift_speeds())
            .and_then(|()| self.validate_scalars())
            .map_err(|(k, m)| TcuConfigError {
                key: format!("{at}.{k}"),
                message: m,
            })
    }

    /// `top_gear` and `gear_ratios`.
    fn validate_gears(&self) -> Result<(), KeyError> {
        if !(1..=6).contains(&self.top_gear) {
            return Err(("top_gear", format!("must be 1..=6, got {}", self.top_gear)));
        }
        if self.gear_ratios.len() != 6
            || self
                .gear_ratios
                .iter()
                .any(|r| !(r.is_finite() && *r > 0.0))
        {
            return Err((
                "gear_ratios",
                "needs 6 positive entries, one per gear".into(),
            ));
        }
        Ok(())
    }

    /// The shift-speed tables (5 entries each, downshifts below upshifts) and the
    /// pre-selection lead times.
    fn validate_shift_speeds(&self) -> Result<(), KeyError> {
        for (name, v) in [
            ("upshift_rpm_full_pedal", &self.upshift_rpm_full_pedal),
            ("upshift_rpm_light_pedal", &self.upshift_rpm_light_pedal),
            ("downshift_rpm", &self.downshift_rpm),
        ] {
            if v.len() != 5 {
                return Err((
                    name,
                    format!("needs 5 entries (one per shift), got {}", v.len()),
                ));
            }
            if let Some(bad) = v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return Err((name, format!("entries must be positive, got {bad}")));
            }
        }
        if self.preselect_lead_s.len() != 5 {
            return Err((
                "preselect_lead_s",
                format!(
                    "needs one number or 5 entries (one per upshift), got {}",
                    self.preselect_lead_s.len()
                ),
            ));
        }
        if let Some(bad) = self
            .preselect_lead_s
            .iter()
            .find(|x| !(x.is_finite() && **x >= 0.0))
        {
            return Err((
                "preselect_lead_s",
                format!("entries must be zero or positive, got {bad}"),
            ));
        }
        for i in 0..5 {
            if self.downshift_rpm[i]
                >= self.upshift_rpm_light_pedal[i].min(self.upshift_rpm_full_pedal[i])
            {
                return Err((
                    "downshift_rpm",
                    format!("entry {i} must be below the upshift speeds (hysteresis)"),
                ));
            }
        }
        Ok(())
    }

    /// Forces, times, speeds and pedal thresholds: positive, or zero or positive, or within 0..1.
    fn validate_scalars(&self) -> Result<(), KeyError> {
        let positive = [
            ("fork_force_n", self.fork_force_n),
            ("clutch_closed_force_n", self.clutch_closed_force_n),
            ("crossing_time_s", self.crossing_time_s),
            ("crossing_hold_margin", self.crossing_hold_margin),
            ("inertia_phase_timeout_s", self.inertia_phase_timeout_s),
            ("preselect_timeout_s", self.preselect_timeout_s),
            ("lock_slip_rad_s", self.lock_slip_rad_s),
            ("launch_engine_speed_rpm", self.launch_engine_speed_rpm),
            (
                "launch_min_engine_speed_rpm",
                self.launch_min_engine_speed_rpm,
            ),
            ("launch_gain_n_s_rad", self.launch_gain_n_s_rad),
            ("clutch_torque_per_n_nm", self.clutch_torque_per_n_nm),
            ("stop_speed_m_s", self.stop_speed_m_s),
            ("kickdown_max_rpm", self.kickdown_max_rpm),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((k, format!("must be a positive number, got {v}")));
            }
        }
        for (k, v) in [
            (
                "inertia_torque_reduction_nm",
                self.inertia_torque_reduction_nm,
            ),
            ("pedal_released", self.pedal_released),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((k, format!("must be zero or positive, got {v}")));
            }
        }
        if !(0.0..=1.0).contains(&self.kickdown_pedal) {
            return Err((
                "kickdown_pedal",
                format!("must be within 0..1, got {}", self.kickdown_pedal),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../bench-configs/tcu_reference.toml");

    fn with_lead(lead: &str) -> Result<TcuConfig, String> {
        let text: String = SHIPPED
            .lines()
            .map(|l| {
                if l.starts_with("preselect_lead_s") {
                    format!("preselect_lead_s = {lead}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let c: TcuConfig = toml::from_str(&text).map_err(|e| e.to_string())?;
        c.validate("tcu").map_err(|e| e.to_string())?;
        Ok(c)
    }

    #[test]
    fn preselect_lead_is_one_number_or_one_per_upshift() {
        let one = with_lead("0.4").expect("a single lead parses");
        assert_eq!(one.preselect_lead_s, vec![0.4; 5]);
        let five = with_lead("[0.8, 0.3, 0.3, 0.2, 0.1]").expect("5 leads parse");
        assert_eq!(five.preselect_lead_s, vec![0.8, 0.3, 0.3, 0.2, 0.1]);
        let short = with_lead("[0.8, 0.3]").expect_err("2 entries are refused");
        assert!(short.contains("preselect_lead_s"), "{short}");
        let negative = with_lead("[0.8, 0.3, 0.3, -0.2, 0.1]").expect_err("negative refused");
        assert!(negative.contains("preselect_lead_s"), "{negative}");
        assert!(with_lead("\"long\"").is_err(), "a string is refused");
    }
}
