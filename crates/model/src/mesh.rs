//! One gear mesh: backlash, time-varying mesh stiffness, contact damping and the oil squeeze
//! film between unloaded teeth (paper eq. 21-29 as corrected in docs/model.md).
//!
//! Sign convention: `x = r_p θ_p − r_w θ_w` along the pitch line, pinion minus wheel.
//! `x ≥ b`: the pinion's drive flank is in contact (pinion drives the wheel).
//! `x ≤ −b`: back-flank contact (the wheel drives the pinion, or a rebound).
//! The contact force `F` acts on the pinion as `−F r_p` and on the wheel as `+F r_w`.

use crate::film::SqueezeFilm;
use crate::lumped::{damping_for_ratio, reduced};
use crate::params::MeshCommon;
use std::f64::consts::PI;

/// Which flank, if any, is in contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Flank {
    #[default]
    Free,
    Drive,
    Back,
}

impl Flank {
    /// The flank in contact at relative displacement `x` with half backlash `b`.
    #[inline]
    pub fn at(x: f64, b: f64) -> Flank {
        if x >= b {
            Flank::Drive
        } else if x <= -b {
            Flank::Back
        } else {
            Flank::Free
        }
    }
}

/// How far the teeth are pressed into each other (m, signed like `x`; 0 while apart).
#[inline]
pub fn penetration_m(x: f64, b: f64) -> f64 {
    match Flank::at(x, b) {
        Flank::Drive => x - b,
        Flank::Back => x + b,
        Flank::Free => 0.0,
    }
}

/// Mesh stiffness (N/m, eq. 22) at position `x_in_pitch` (m) in the base pitch `base_pitch_m`:
/// the sum over every tooth pair whose position lies inside the contact length `[0, ε X_z]`.
fn stiffness_n_m(common: &MeshCommon, base_pitch_m: f64, x_in_pitch: f64) -> f64 {
    let eps = common.total_contact_ratio;
    let mut k = 0.0;
    let pairs = eps.ceil() as i32 + 1;
    for j in 0..pairs {
        let xj = x_in_pitch + f64::from(j) * base_pitch_m;
        if (0.0..=eps * base_pitch_m).contains(&xj) {
            let u = (xj - eps * base_pitch_m / 2.0)
                / (1.125 * common.transverse_contact_ratio * base_pitch_m);
            k += common.pair_stiffness_n_m * (common.stiffness_shape_ca * u.abs().powi(3)).exp();
        }
    }
    k
}

/// Geometry and tribology of one pair, derived once at build.
#[derive(Debug, Clone)]
pub struct Mesh {
    pub pinion_radius_m: f64,
    pub wheel_radius_m: f64,
    pub pinion_teeth: u32,
    pub half_backlash_m: f64,
    /// Transverse base pitch `X_z = π m_t cos α`: one tooth along the base circle.
    pub base_pitch_m: f64,
    /// `z / 2π`: base pitches per radian of pinion rotation.
    teeth_per_rad: f64,
    /// `K` over one base pitch, `stiffness_table_points + 1` entries, closed periodically.
    stiffness_table_n_m: Vec<f64>,
    /// Derivative of the stiffness per radian of pinion rotation, `dK/dθ_p` (N/(m rad)).
    stiffness_slope_n_m_rad: Vec<f64>,
    pub mean_stiffness_n_m: f64,
    pub contact_damping_n_s_m: f64,
    /// Equivalent (reduced) mass of the pair along the pitch line (kg).
    pub equivalent_mass_kg: f64,
    /// `r_p² / J_p + r_w² / J_w`: the pair's inverse mass along the pitch line (1/kg).
    inverse_mass_per_kg: f64,
    /// The oil squeeze film between the teeth while they are apart.
    film: SqueezeFilm,
    pub impact_speed_min_m_s: f64,
}

/// Force of the mesh at one instant, from positions and velocities.
#[derive(Debug, Clone, Copy, Default)]
pub struct MeshContact {
    pub flank: Flank,
    /// Elastic plus contact-damping force along the pitch line (N), zero when free.
    pub force_n: f64,
    /// Torque on the pinion from the varying stiffness (`−½ dK/dθ_p δ²`, N m): it keeps the
    /// parametric spring conservative. Zero when free.
    pub stiffness_torque_nm: f64,
    /// The spring part `K(X) δ` of the force (N), before the no-pull clamp; zero when free.
    pub spring_force_n: f64,
    /// Potential energy in the teeth (J).
    pub elastic_energy_j: f64,
}

impl Mesh {
    /// Builds a mesh from its pair geometry, the common tooth and film parameters and the oil's
    /// dynamic viscosity (Pa s).
    pub fn new(
        common: &MeshCommon,
        oil_viscosity_pa_s: f64,
        pinion_radius_m: f64,
        wheel_radius_m: f64,
        pinion_teeth: u32,
        pinion_inertia_kg_m2: f64,
        wheel_inertia_kg_m2: f64,
    ) -> Mesh {
        let alpha = common.pressure_angle_deg.to_radians();
        let module_m = 2.0 * pinion_radius_m / f64::from(pinion_teeth);
        let base_pitch_m = PI * module_m * alpha.cos();
        let n = common.stiffness_table_points;
        let step = base_pitch_m / n as f64;
        let mut stiffness_table_n_m: Vec<f64> = (0..=n)
            .map(|i| stiffness_n_m(common, base_pitch_m, i as f64 * step))
            .collect();
        // The tooth pairs' positions are arcs of the base circle, `X = r_b θ_p`: one base pitch
        // per tooth, so K(θ_p) repeats exactly z times per revolution.
        let teeth_per_rad = f64::from(pinion_teeth) / (2.0 * PI);
        let step_rad = 1.0 / (teeth_per_rad * n as f64);
        // A new pair enters at the start of each base pitch: K jumps there. Closing the table on
        // its first value smears that jump over the last cell, as interpolation smears the exit
        // jump mid-pitch, so that the slope force `−½ K' δ²` accounts for both and the mesh
        // stays conservative.
        stiffness_table_n_m[n] = stiffness_table_n_m[0];
        let stiffness_slope_n_m_rad: Vec<f64> = (0..n)
            .map(|i| (stiffness_table_n_m[i + 1] - stiffness_table_n_m[i]) / step_rad)
            .collect();
        let mean_stiffness_n_m = stiffness_table_n_m[..n].iter().sum::<f64>() / n as f64;
        let m_p = pinion_inertia_kg_m2 / (pinion_radius_m * pinion_radius_m);
        let m_w = wheel_inertia_kg_m2 / (wheel_radius_m * wheel_radius_m);
        // A driven pinion (the rig's) has infinite inertia: the wheel alone sets the mass.
        let m_eq = reduced(m_p, m_w);
        let inverse_mass_per_kg = pinion_radius_m * pinion_radius_m * (1.0 / pinion_inertia_kg_m2)
            + wheel_radius_m * wheel_radius_m * (1.0 / wheel_inertia_kg_m2);
        let contact_damping_n_s_m =
            damping_for_ratio(common.contact_damping_ratio, mean_stiffness_n_m, m_eq);
        // Flank radii of curvature at the pitch point: r_pitch sin α (the paper's cylinders).
        let r1 = pinion_radius_m * alpha.sin();
        let r2 = wheel_radius_m * alpha.sin();
        // The gap to the flank approached runs from the minimum film to the whole backlash.
        let film = SqueezeFilm::new(
            2.0 * r1 * r2 / (r1 + r2),
            common.film_semi_length_m,
            oil_viscosity_pa_s,
            common.face_width_m,
            common.min_film_m,
            2.0 * common.half_backlash_m,
            common.squeeze_table_points,
        );
        Mesh {
            pinion_radius_m,
            wheel_radius_m,
            pinion_teeth,
            half_backlash_m: common.half_backlash_m,
            base_pitch_m,
            teeth_per_rad,
            stiffness_table_n_m,
            stiffness_slope_n_m_rad,
            mean_stiffness_n_m,
            contact_damping_n_s_m,
            equivalent_mass_kg: m_eq,
            inverse_mass_per_kg,
            film,
            impact_speed_min_m_s: common.impact_speed_min_m_s,
        }
    }

    /// Mesh stiffness `K` (N/m) and its slope `dK/dθ_p` (N/(m rad)) at pinion angle `θ_p`
    /// (rad). Eq. 22's position is the base-circle arc `X = r_b θ_p`, so the phase in the base
    /// pitch is `z θ_p / 2π` (mod 1).
    #[inline]
    pub fn stiffness_at(&self, theta_p_rad: f64) -> (f64, f64) {
        let n = self.stiffness_slope_n_m_rad.len();
        // `u - floor(u)` is `u.rem_euclid(1.0)` bit for bit (both round the same exact
        // difference) without the soft `fmod` call, 9 % of a lockstep run's CPU.
        let u = theta_p_rad * self.teeth_per_rad;
        let phase = (u - crate::wrap::floor(u)) * n as f64;
        let i = (phase as usize).min(n - 1);
        let frac = phase - i as f64;
        let slope = self.stiffness_slope_n_m_rad[i];
        let k = self.stiffness_table_n_m[i]
            + frac * (self.stiffness_table_n_m[i + 1] - self.stiffness_table_n_m[i]);
        (k, slope)
    }

    /// Relative displacement `x` (m) and velocity `ẋ` (m/s) from the two bodies' states.
    #[inline]
    pub fn relative(&self, theta_p: f64, omega_p: f64, theta_w: f64, omega_w: f64) -> (f64, f64) {
        (
            self.pinion_radius_m * theta_p - self.wheel_radius_m * theta_w,
            self.pinion_radius_m * omega_p - self.wheel_radius_m * omega_w,
        )
    }

    /// Contact force when the teeth touch (eq. 21-22 with the backlash offset; never pulling).
    #[inline]
    pub fn contact(&self, theta_p_rad: f64, x: f64, xdot: f64, damping_on: bool) -> MeshContact {
        let b = self.half_backlash_m;
        let flank = Flank::at(x, b);
        if flank == Flank::Free {
            return MeshContact::default();
        }
        let penetration = penetration_m(x, b);
        let (k, dk) = self.stiffness_at(theta_p_rad);
        let c = if damping_on {
            self.contact_damping_n_s_m
        } else {
            0.0
        };
        let spring = k * penetration;
        let mut force = spring + c * xdot;
        // The teeth push, they never pull (Modelica ElastoBacklash does the same).
        force = match flank {
            Flank::Drive => force.max(0.0),
            Flank::Back => force.min(0.0),
            Flank::Free => 0.0,
        };
        MeshContact {
            flank,
            force_n: force,
            stiffness_torque_nm: -0.5 * dk * penetration * penetration,
            spring_force_n: spring,
            elastic_energy_j: 0.5 * k * penetration * penetration,
        }
    }

    /// Contact force for a substep of `h` in which the teeth are predicted to meet or part
    /// (`x + h ẋ` on the other side of a flank than `x`), `None` otherwise: the discrete gradient
    /// `(V(x + h ẋ) − V(x)) / (h ẋ)` of the contact potential `V = ½ K(X) δ²`. The explicit
    /// `K δ` at the start of such a substep switches the spring on (or off) a fraction of a
    /// substep late; where a contact lasts only a few substeps (the final drive's 1.37e-5 kg m²
    /// pinions, omega h ~ 0.9 at 5 us) that error pumps energy into every impact. The gradient
    /// does the spring's work over the predicted path exactly. Never pulling; no damping or
    /// slope force in that substep.
    #[inline]
    pub fn switching_force(&self, theta_p_rad: f64, x: f64, xdot: f64, h: f64) -> Option<f64> {
        let b = self.half_backlash_m;
        let dx = h * xdot;
        let x1 = x + dx;
        let apart_now = Flank::at(x, b) == Flank::Free;
        let apart_then = Flank::at(x1, b) == Flank::Free;
        if apart_now == apart_then || dx == 0.0 {
            return None;
        }
        let (k, _) = self.stiffness_at(theta_p_rad);
        let potential = |y: f64| {
            let d = penetration_m(y, b);
            0.5 * k * d * d
        };
        Some((potential(x1) - potential(x)) / dx)
    }

    /// The oil gap (m) to the flank that teeth apart at `|x| < b`, moving at `ẋ`, approach.
    #[inline]
    fn gap_ahead_m(&self, x: f64, xdot: f64) -> f64 {
        let b = self.half_backlash_m;
        if xdot > 0.0 {
            b - x
        } else {
            b + x
        }
    }

    /// Squeeze-film damping coefficient `S(h)` (N s/m) for teeth apart at `|x| < b`, moving at
    /// `ẋ`: `h` is the oil gap to the flank being approached, clamped to the minimum film.
    pub fn squeeze_coefficient(&self, x: f64, xdot: f64) -> f64 {
        self.film.coefficient(self.gap_ahead_m(x, xdot))
    }

    /// Squeeze-film force (N) over a substep of `h` for teeth apart at `x`, approaching at
    /// `ẋ` before it: the film is a damper far too stiff for an explicit step near the flanks,
    /// so the force is the implicit one, `S ẋ⁺` with `ẋ⁺ = ẋ / (1 + w S h)`, `w` the pair's
    /// inverse mass. Apply it as `−F r_p` on the pinion and `+F r_w` on the wheel.
    #[inline]
    pub fn squeeze_film_force_n(&self, x: f64, xdot: f64, h: f64) -> f64 {
        // With S = n / d: S ẋ / (1 + w S h) = n ẋ / (d + w h n), one division.
        let (n, d) = self.film.coefficient_ratio(self.gap_ahead_m(x, xdot));
        n * xdot / (d + self.inverse_mass_per_kg * h * n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn common() -> MeshCommon {
        MeshCommon {
            half_backlash_m: 40e-6,
            pressure_angle_deg: 20.0,
            transverse_contact_ratio: 1.5,
            total_contact_ratio: 2.5,
            stiffness_shape_ca: -3.0,
            pair_stiffness_n_m: 2.0e8,
            contact_damping_ratio: 0.05,
            face_width_m: 15e-3,
            film_semi_length_m: 2e-3,
            min_film_m: 0.4e-6,
            impact_speed_min_m_s: 1e-4,
            stiffness_table_points: 256,
            squeeze_table_points: 256,
        }
    }

    fn first_gear() -> Mesh {
        Mesh::new(&common(), 0.02, 13.24e-3, 51.76e-3, 11, 1.38e-5, 1.36e-3)
    }

    #[test]
    fn module_and_base_pitch_follow_radius_and_teeth() {
        let m = first_gear();
        let module = m.base_pitch_m / (PI * 20f64.to_radians().cos());
        assert!((module - 2.407e-3).abs() < 1e-6, "module {module}");
    }

    /// Angle of one tooth (rad).
    fn tooth_rad(m: &Mesh) -> f64 {
        2.0 * PI / f64::from(m.pinion_teeth)
    }

    #[test]
    fn the_pitch_phase_is_rem_euclid_bit_for_bit() {
        let m = first_gear();
        let reference = |theta: f64| {
            let n = m.stiffness_slope_n_m_rad.len();
            let phase = (theta * m.teeth_per_rad).rem_euclid(1.0) * n as f64;
            let i = (phase as usize).min(n - 1);
            let frac = phase - i as f64;
            let t = &m.stiffness_table_n_m;
            (
                t[i] + frac * (t[i + 1] - t[i]),
                m.stiffness_slope_n_m_rad[i],
            )
        };
        let tooth = tooth_rad(&m);
        let mut theta: f64 = -3.7e4;
        while theta < 3.7e4 {
            for t in [theta, -theta, theta.round() * tooth, -1e-300, -1e-17, 1e-17] {
                let (a, b) = (m.stiffness_at(t), reference(t));
                assert_eq!(
                    (a.0.to_bits(), a.1.to_bits()),
                    (b.0.to_bits(), b.1.to_bits()),
                    "at {t}"
                );
            }
            theta += 0.618_034 * tooth + 1e-3;
        }
    }

    #[test]
    fn stiffness_is_between_two_and_three_pairs() {
        let m = first_gear();
        // ε = 2.5: two or three pairs, the end pairs at about 0.3 k_p.
        for i in 0..100 {
            let (k, _) = m.stiffness_at(i as f64 / 100.0 * tooth_rad(&m));
            assert!(k > 1.3 * 2.0e8 && k < 3.0 * 2.0e8, "K = {k}");
        }
    }

    #[test]
    fn stiffness_repeats_exactly_z_times_per_revolution() {
        // Every pinion of the box (11..39 teeth): K(θ + 2π/z) = K(θ), over several revolutions
        // and backwards; and the mesh cycle is z per revolution, not the 1.064 z that a phase
        // from the pitch circle (X = r_p θ) would give.
        for (teeth, r_p) in [
            (11, 13.24e-3),
            (19, 20.58e-3),
            (25, 26.21e-3),
            (39, 34.26e-3),
        ] {
            let m = Mesh::new(&common(), 0.02, r_p, 65e-3 - r_p, teeth, 1e-4, 1e-3);
            let tooth = tooth_rad(&m);
            let k_mean = m.mean_stiffness_n_m;
            for i in 0..500 {
                let theta = -7.0 + 0.0371 * f64::from(i);
                let (k0, _) = m.stiffness_at(theta);
                let (k1, _) = m.stiffness_at(theta + tooth);
                let (k5, _) = m.stiffness_at(theta + 5.0 * tooth);
                assert!(
                    (k1 - k0).abs() < 1e-6 * k_mean && (k5 - k0).abs() < 1e-6 * k_mean,
                    "{teeth} teeth at {theta} rad: {k0} {k1} {k5}"
                );
            }
            // Mesh cycles in one revolution: the order with the largest Fourier amplitude.
            let n = 64 * teeth as usize;
            let amplitude = |order: f64| {
                let (mut c, mut s) = (0.0, 0.0);
                for j in 0..n {
                    let theta = 2.0 * PI * j as f64 / n as f64;
                    let (k, _) = m.stiffness_at(theta);
                    c += k * (order * theta).cos();
                    s += k * (order * theta).sin();
                }
                (c * c + s * s).sqrt() / n as f64
            };
            let z = f64::from(teeth);
            let at_z = amplitude(z);
            for other in [z - 1.0, z + 1.0, (z * 1.064).round().max(z + 1.0)] {
                assert!(
                    at_z > 10.0 * amplitude(other),
                    "{teeth} teeth: order {z} {at_z:.3e}, order {other} {:.3e}",
                    amplitude(other)
                );
            }
        }
    }

    #[test]
    fn contact_force_acts_on_penetration_and_never_pulls() {
        let m = first_gear();
        let b = m.half_backlash_m;
        assert_eq!(m.contact(0.0, 0.5 * b, 1.0, true).flank, Flank::Free);
        let c = m.contact(0.0, b + 1e-6, 0.0, true);
        assert_eq!(c.flank, Flank::Drive);
        let (k, _) = m.stiffness_at(0.0);
        assert!((c.force_n - k * 1e-6).abs() < 1e-9 * k);
        // Separating fast: damping would pull, the clamp forbids it.
        let c = m.contact(0.0, b + 1e-9, -10.0, true);
        assert_eq!(c.force_n, 0.0);
        let c = m.contact(0.0, -b - 1e-6, 0.0, true);
        assert!(c.force_n < 0.0 && c.flank == Flank::Back);
    }

    #[test]
    fn switching_force_does_the_spring_work_over_the_predicted_path_and_never_pulls() {
        let m = first_gear();
        let b = m.half_backlash_m;
        let h = 5e-6;
        let (k, _) = m.stiffness_at(0.0);
        // Staying apart or staying in contact: not a switching substep.
        assert!(m.switching_force(0.0, 0.0, 1.0, h).is_none());
        assert!(m.switching_force(0.0, b + 1e-6, 0.01, h).is_none());
        // Entering the drive flank: work = V(x1) - V(x0) = V(x1).
        let (x0, v) = (b - 2e-6, 1.0);
        let f = m.switching_force(0.0, x0, v, h).expect("entry");
        let d1 = x0 + h * v - b;
        assert!(
            f > 0.0 && f < k * d1,
            "a fraction of the end spring force: {f}"
        );
        assert!((f * h * v - 0.5 * k * d1 * d1).abs() < 1e-12 * k * d1 * d1);
        // Leaving the back flank: pushes the teeth apart (negative), gives back V(x0).
        let (x0, v) = (-b - 1e-6, 1.0);
        let f = m.switching_force(0.0, x0, v, h).expect("exit");
        assert!(f < 0.0 && f > -k * 1e-6);
        assert!((f * h * v + 0.5 * k * 1e-12).abs() < 1e-12 * k * 1e-12);
    }

    #[test]
    fn the_squeeze_force_is_the_implicit_damper_step() {
        let m = first_gear();
        let b = m.half_backlash_m;
        let h = 5e-6;
        for (x, xdot) in [
            (0.0, 1.0),
            (0.9 * b, 0.3),
            (0.9 * b, -0.3),
            (-0.99 * b, -2.0),
        ] {
            let s = m.squeeze_coefficient(x, xdot);
            let implicit = s * xdot / (1.0 + m.inverse_mass_per_kg * s * h);
            let force = m.squeeze_film_force_n(x, xdot, h);
            assert!(
                (force - implicit).abs() <= 1e-12 * implicit.abs(),
                "at x {x}, xdot {xdot}: {force} against {implicit}"
            );
            // Implicit: never more than stops the teeth within the substep.
            assert!(force.abs() * m.inverse_mass_per_kg * h <= xdot.abs());
        }
    }

    #[test]
    fn squeeze_film_grows_towards_the_flank_approached_and_is_finite() {
        let m = first_gear();
        let b = m.half_backlash_m;
        let mid = m.squeeze_coefficient(0.0, 1.0);
        let near = m.squeeze_coefficient(0.9 * b, 1.0);
        let away = m.squeeze_coefficient(0.9 * b, -1.0);
        assert!(near > 10.0 * mid, "near {near} mid {mid}");
        assert!(
            away < mid,
            "moving away from the near flank sees the far gap"
        );
        let at_flank = m.squeeze_coefficient(b, 1.0);
        assert!(at_flank.is_finite() && at_flank > near);
        // Magnitude check by hand for gear 1 at h = h_min (see docs/model.md): about 3.4e3 N s/m.
        assert!((2.5e3..4.5e3).contains(&at_flank), "S(h_min) = {at_flank}");
    }
}
