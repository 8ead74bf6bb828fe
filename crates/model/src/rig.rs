//! The single unloaded pair on the paper's test rig (Fig. 3): the pinion's speed is imposed,
//! `ω_p(t) = ω0 + Δω sin(2π f t)`, the wheel is free with bearing drag, the contact is the full
//! mesh model. The model's smallest honest check, and where the oil parameters are calibrated.

use crate::drag::Drag;
use crate::mesh::{Flank, Mesh};
use crate::params::RigParams;
use crate::rattle::MeshTick;
use std::f64::consts::PI;

/// Outputs of one rig tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct RigOutputs {
    pub time_s: f64,
    pub pinion_speed_rad_s: f64,
    pub wheel_speed_rad_s: f64,
    pub mesh: MeshTick,
    /// Cumulative heat in squeeze film, contact damping and drag (J).
    pub dissipated_j: f64,
}

#[derive(Debug, Clone)]
pub struct Rig {
    mesh: Mesh,
    wheel_inertia_kg_m2: f64,
    omega0_rad_s: f64,
    amplitude_rad_s: f64,
    fluctuation_rad_s: f64,
    drag: Drag,
    substep_s: f64,
    /// Substeps done so far: time is `substeps · h`, never accumulated in floating point.
    substeps_done: u64,
    sub_h: f64,
    theta_w: f64,
    omega_w: f64,
    flank: Flank,
    out: RigOutputs,
}

impl Rig {
    pub fn new(p: &RigParams) -> Rig {
        let mu = crate::oil::dynamic_viscosity_pa_s(&p.oil, p.oil.temperature_c);
        let mesh = Mesh::new(
            &p.mesh,
            mu,
            p.pinion_pitch_radius_m,
            p.wheel_pitch_radius_m,
            p.pinion_teeth,
            // The pinion is driven: infinite inertia in the contact damping's equivalent mass.
            f64::INFINITY,
            p.wheel_inertia_kg_m2,
        );
        let rpm = PI / 30.0;
        let omega0 = p.mean_speed_rpm * rpm;
        let omega_w = omega0 * p.pinion_pitch_radius_m / p.wheel_pitch_radius_m;
        Rig {
            mesh,
            wheel_inertia_kg_m2: p.wheel_inertia_kg_m2,
            omega0_rad_s: omega0,
            amplitude_rad_s: p.speed_amplitude_rpm * rpm,
            fluctuation_rad_s: 2.0 * PI * p.fluctuation_hz,
            drag: Drag::new(&p.drag, mu),
            substep_s: p.solver.substep_s,
            substeps_done: 0,
            sub_h: p.solver.substep_s,
            theta_w: 0.0,
            omega_w,
            flank: Flank::Free,
            out: RigOutputs {
                wheel_speed_rad_s: omega_w,
                pinion_speed_rad_s: omega0,
                ..RigOutputs::default()
            },
        }
    }

    /// Imposed pinion angle and speed at time t (θ_p(0) = 0).
    #[inline]
    fn pinion(&self, t: f64) -> (f64, f64) {
        let f = self.fluctuation_rad_s;
        let a = self.amplitude_rad_s;
        let omega = self.omega0_rad_s + a * (f * t).sin();
        let theta = if f > 0.0 {
            self.omega0_rad_s * t + a / f * (1.0 - (f * t).cos())
        } else {
            self.omega0_rad_s * t
        };
        (theta, omega)
    }

    pub fn step(&mut self, dt_s: f64) -> &RigOutputs {
        let n = ((dt_s / self.substep_s).round() as u64).max(1);
        let h = dt_s / n as f64;
        if (h - self.sub_h).abs() > 1e-15 && self.substeps_done > 0 {
            // A changed tick length: keep time exact by rebasing the substep count.
            let t = self.substeps_done as f64 * self.sub_h;
            self.substeps_done = (t / h).round() as u64;
        }
        self.sub_h = h;
        let m = &self.mesh;
        let mut tick = MeshTick::default();
        let inv_j = 1.0 / self.wheel_inertia_kg_m2;
        for _ in 0..n {
            let t = self.substeps_done as f64 * h;
            let (theta_p, omega_p) = self.pinion(t);
            let mut torque = 0.0;
            let mut dissipative_n = 0.0;
            if self.flank != Flank::Free {
                let (x, xd) = m.relative(theta_p, omega_p, self.theta_w, self.omega_w);
                let c = m.contact(theta_p, x, xd, true);
                torque += c.force_n * m.wheel_radius_m;
                if c.flank != Flank::Free {
                    dissipative_n = c.force_n - c.spring_force_n;
                }
                tick.record_force(c.force_n);
            }
            let drag = self.drag.torque_nm(self.omega_w);
            torque -= drag;
            let omega_before = self.omega_w;
            self.omega_w += h * torque * inv_j;
            let (theta_p1, omega_p1) = self.pinion(t + h);
            let mut squeeze_n = 0.0;
            if self.flank == Flank::Free {
                let (x, _) = m.relative(theta_p, omega_p, self.theta_w, self.omega_w);
                let xd = m.pinion_radius_m * omega_p1 - m.wheel_radius_m * self.omega_w;
                squeeze_n = m.squeeze_film_force_n(x, xd, h);
                self.omega_w += m.wheel_radius_m * squeeze_n * h * inv_j;
                tick.force_n = squeeze_n;
            }
            self.theta_w += h * self.omega_w;
            self.substeps_done += 1;
            let wm = 0.5 * (omega_before + self.omega_w);
            let xd_mid = m.pinion_radius_m * 0.5 * (omega_p + omega_p1) - m.wheel_radius_m * wm;
            self.out.dissipated_j += (dissipative_n + squeeze_n) * xd_mid * h + drag * wm * h;
            let (x, xd) = m.relative(theta_p1, omega_p1, self.theta_w, self.omega_w);
            self.flank =
                tick.record_substep(self.flank, x, xd, m.half_backlash_m, m.impact_speed_min_m_s);
        }
        let t = self.substeps_done as f64 * h;
        let (_, omega_p) = self.pinion(t);
        self.out.time_s = t;
        self.out.pinion_speed_rad_s = omega_p;
        self.out.wheel_speed_rad_s = self.omega_w;
        self.out.mesh = tick;
        &self.out
    }

    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }
}
