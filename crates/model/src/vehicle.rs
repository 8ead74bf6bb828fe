//! The road load on the vehicle, referred to the body that carries it: rolling resistance,
//! aerodynamic drag, grade and brake.

use crate::params::VehicleParams;

#[derive(Debug, Clone, Copy)]
pub struct RoadLoad {
    /// Body speed to vehicle speed (m/s per rad/s).
    pub speed_per_rad_s: f64,
    rolling_nm: f64,
    aero_nm_per_v2: f64,
    grade_nm: f64,
    max_brake_nm: f64,
    standstill_rad_s: f64,
}

impl RoadLoad {
    /// The vehicle's road load referred to the differential wheel D.
    pub fn new(v: &VehicleParams) -> RoadLoad {
        let to_d = v.wheel_radius_m / v.axle_ratio;
        RoadLoad {
            speed_per_rad_s: to_d,
            rolling_nm: to_d * v.mass_kg * v.gravity_m_s2 * v.rolling_resistance,
            aero_nm_per_v2: to_d * 0.5 * v.air_density_kg_m3 * v.drag_area_m2,
            grade_nm: to_d * v.mass_kg * v.gravity_m_s2 * (v.grade_percent / 100.0).atan().sin(),
            max_brake_nm: v.max_brake_torque_nm / v.axle_ratio,
            standstill_rad_s: v.standstill_speed_rad_s,
        }
    }

    /// Road load (N m, positive opposes forward motion) at body speed and brake pedal.
    #[inline]
    pub fn torque_nm(&self, omega_rad_s: f64, brake: f64) -> f64 {
        let v = omega_rad_s * self.speed_per_rad_s;
        let fade = omega_rad_s / (omega_rad_s.abs() + self.standstill_rad_s);
        (self.rolling_nm + self.max_brake_nm * brake.clamp(0.0, 1.0)) * fade
            + self.aero_nm_per_v2 * v * v.abs()
            + self.grade_nm
    }
}
