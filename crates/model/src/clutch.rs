//! Wet clutch with Stribeck friction (paper eq. 30-32, with the friction faces the paper leaves
//! out) and its clamp-force actuator (first-order lag plus rate limit).
//!
//! Stick and slip are resolved at velocity level in the solver (a discrete Karnopp model): this
//! module gives the torque bound for the current state; the solver finds the torque within it.

use crate::params::ClutchParams;

#[derive(Debug, Clone)]
pub struct Clutch {
    p: ClutchParams,
    /// Mean friction radius times faces: torque per newton of clamp force per unit μ (m).
    lever_m: f64,
    /// Actual clamp force (N).
    pub clamp_force_n: f64,
    /// Viscous drag of the oil between the open plates (N m per rad/s of slip).
    open_drag_nm_s_rad: f64,
}

impl Clutch {
    /// A clutch with oil of dynamic viscosity `oil_viscosity_pa_s` between its plates.
    pub fn new(p: &ClutchParams, initial_clamp_force_n: f64, oil_viscosity_pa_s: f64) -> Clutch {
        let (ro, ri) = (p.outer_radius_m, p.inner_radius_m);
        let mean_radius_m = 2.0 / 3.0 * (ro.powi(3) - ri.powi(3)) / (ro * ro - ri * ri);
        // Couette shear over each face's annulus: ∫ μ (Δω r / h) r 2π r dr.
        let open_drag_nm_s_rad = f64::from(p.friction_faces)
            * std::f64::consts::PI
            * oil_viscosity_pa_s
            * (ro.powi(4) - ri.powi(4))
            / (2.0 * p.running_clearance_m);
        Clutch {
            open_drag_nm_s_rad,
            lever_m: mean_radius_m * f64::from(p.friction_faces),
            p: p.clone(),
            clamp_force_n: initial_clamp_force_n.clamp(0.0, p.max_clamp_force_n),
        }
    }

    /// The actuator follows the command through its lag, no faster than its rate limit.
    /// Commands outside [0, max] are clamped (the command layer flags them).
    #[inline]
    pub fn update_actuator(&mut self, command_n: f64, dt_s: f64) {
        let target = if command_n.is_finite() {
            command_n.clamp(0.0, self.p.max_clamp_force_n)
        } else {
            0.0
        };
        let wanted = (target - self.clamp_force_n) * (dt_s / self.p.actuator_lag_s).min(1.0);
        let max_step = self.p.actuator_rate_n_s * dt_s;
        self.clamp_force_n += wanted.clamp(-max_step, max_step);
    }

    /// Torque the clutch can carry while stuck (N m).
    #[inline]
    pub fn static_capacity_nm(&self) -> f64 {
        self.p.mu_static * self.clamp_force_n * self.lever_m
    }

    /// Stribeck slip torque magnitude at a slip speed (N m).
    #[inline]
    pub fn slip_torque_nm(&self, slip_rad_s: f64) -> f64 {
        let mu = self.p.mu_inf
            - (self.p.mu_inf - self.p.mu_0)
                * (-slip_rad_s.abs() / self.p.stribeck_speed_rad_s).exp();
        mu * self.clamp_force_n * self.lever_m
    }

    /// Bound on the friction torque for a substep starting at this slip (N m): static capacity
    /// inside the stick band, Stribeck slip torque outside it.
    #[inline]
    pub fn torque_bound_nm(&self, slip_rad_s: f64) -> f64 {
        if slip_rad_s.abs() < self.p.stick_band_rad_s {
            self.static_capacity_nm()
        } else {
            self.slip_torque_nm(slip_rad_s)
        }
    }

    /// Viscous drag of the oil between the plates (N m, from flywheel to hub) at a slip: what
    /// spins an open clutch's hub up, more in cold oil; capped where the film breaks up.
    #[inline]
    pub fn oil_drag_nm(&self, slip_rad_s: f64) -> f64 {
        let cap = self.p.open_drag_max_nm;
        (self.open_drag_nm_s_rad * slip_rad_s).clamp(-cap, cap)
    }

    pub fn max_clamp_force_n(&self) -> f64 {
        self.p.max_clamp_force_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn params() -> ClutchParams {
        ClutchParams {
            hub_inertia_kg_m2: 1e-2,
            mu_static: 0.13,
            mu_0: 0.10,
            mu_inf: 0.12,
            stribeck_speed_rad_s: 5.0,
            stick_band_rad_s: 1e-3,
            outer_radius_m: 0.085,
            inner_radius_m: 0.064,
            friction_faces: 4,
            max_clamp_force_n: 10_000.0,
            actuator_lag_s: 0.015,
            actuator_rate_n_s: 100_000.0,
            running_clearance_m: 0.2e-3,
            open_drag_max_nm: 2.0,
        }
    }

    #[test]
    fn mean_radius_and_capacity() {
        let mut c = Clutch::new(&params(), 10_000.0, 0.02);
        // R_m = 2/3 (Ro³ − Ri³)/(Ro² − Ri²) ≈ 75.0 mm.
        let rm = c.lever_m / 4.0;
        assert!((rm - 0.0750).abs() < 2e-4, "R_m {rm}");
        assert!((c.static_capacity_nm() - 0.13 * 10_000.0 * c.lever_m).abs() < 1e-9);
        // Positive slope: more slip, more torque (no shudder), bounded by μ∞.
        assert!(c.slip_torque_nm(1.0) < c.slip_torque_nm(20.0));
        assert!(c.slip_torque_nm(1e6) <= 0.12 * 10_000.0 * c.lever_m + 1e-9);
        c.update_actuator(-5.0, 1.0);
        assert!(c.clamp_force_n >= 0.0);
    }

    #[test]
    fn open_clutch_drag_is_couette_shear_capped_and_grows_in_cold_oil() {
        let warm = Clutch::new(&params(), 0.0, 0.02);
        let cold = Clutch::new(&params(), 0.0, 0.07);
        // 4 faces, π μ (Ro⁴ − Ri⁴) / (2 h) = 0.0222 N m s/rad at 0.02 Pa s, 0.2 mm.
        let c = 4.0 * std::f64::consts::PI * 0.02 * (0.085f64.powi(4) - 0.064f64.powi(4)) / 4e-4;
        assert!((warm.oil_drag_nm(10.0) - 10.0 * c).abs() < 1e-12);
        assert!(cold.oil_drag_nm(10.0) > 3.0 * warm.oil_drag_nm(10.0));
        assert_eq!(warm.oil_drag_nm(1e4), 2.0);
        assert_eq!(warm.oil_drag_nm(-1e4), -2.0);
    }

    #[test]
    fn actuator_lags_and_is_rate_limited() {
        let mut c = Clutch::new(&params(), 0.0, 0.02);
        c.update_actuator(10_000.0, 1e-3);
        assert!(
            c.clamp_force_n <= 100.0 + 1e-9,
            "rate limit 100 kN/s over 1 ms"
        );
        let mut c = Clutch::new(&params(), 0.0, 0.02);
        for _ in 0..15 {
            c.update_actuator(1_000.0, 1e-3);
        }
        // One time constant: about 63 % of the step.
        assert!(
            (c.clamp_force_n - 632.0).abs() < 30.0,
            "{}",
            c.clamp_force_n
        );
        c.update_actuator(f64::NAN, 1e-3);
        assert!(c.clamp_force_n.is_finite());
    }
}
