//! The energy books: every element's work over a substep on the mid-step velocities (which makes
//! `work_in + conservative_work − dissipated = Δkinetic` exact), and the stored energies.

use super::substep::{Friction, SubstepForces};
use super::*;

impl DriveLine {
    pub(super) fn account_energy(
        &mut self,
        omega0: &[f64; BODY_COUNT],
        h: f64,
        f: &SubstepForces,
        friction: &Friction,
        totals: &mut TickTotals,
    ) {
        let mid = |i: usize| 0.5 * (omega0[i] + self.omega[i]);
        let mut dissipated = 0.0;
        for (i, s) in self.shafts.iter().enumerate() {
            dissipated += f.shaft_damper_nm[i] * (mid(s.a) - mid(s.b)) * h;
        }
        for c in 0..2 {
            dissipated += f.clutch_oil_nm[c] * (mid(F) - mid(CLUTCH_HUB[c])) * h;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let xd_mid = m.pinion_radius_m * mid(p) - m.wheel_radius_m * mid(w);
            dissipated += (f.mesh_dissipative_n[i] + f.squeeze_n[i]) * xd_mid * h;
        }
        for g in 1..=6 {
            dissipated += f.drag_nm[g - 1] * mid(wheel(g)) * h;
        }
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g != 0 {
                dissipated +=
                    f.dog_damper_nm[shaft] * (mid(wheel(g)) - mid(SHAFT_OUTPUT[shaft])) * h;
            }
        }
        if let Some(axle) = &self.axle {
            dissipated += f.axle_damper_nm * (mid(axle.a) - mid(axle.b)) * h;
        }
        for k in 0..friction.count {
            let (a, b) = friction.bodies[k];
            let heat = friction.torque_nm[k] * (mid(a) - mid(b)) * h;
            dissipated += heat;
            if k < 2 {
                totals.slip_energy_j[k] += heat;
                totals.clutch_torque_nm[k] = friction.torque_nm[k];
            }
        }
        for shaft in 0..2 {
            let slot = friction.cone_slot[shaft];
            totals.cone_torque_nm[shaft] = if slot != usize::MAX {
                friction.torque_nm[slot]
            } else {
                0.0
            };
        }
        let mut conservative = 0.0;
        for (i, s) in self.shafts.iter().enumerate() {
            conservative -= f.shaft_spring_nm[i] * (mid(s.a) - mid(s.b)) * h;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let xd_mid = m.pinion_radius_m * mid(p) - m.wheel_radius_m * mid(w);
            conservative += (f.mesh_stiffness_nm[i] * mid(p) - f.mesh_elastic_n[i] * xd_mid) * h;
        }
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g != 0 {
                conservative -=
                    f.dog_spring_nm[shaft] * (mid(wheel(g)) - mid(SHAFT_OUTPUT[shaft])) * h;
            }
        }
        if let Some(axle) = &self.axle {
            conservative -= f.axle_spring_nm * (mid(axle.a) - mid(axle.b)) * h;
        }
        self.ledger.conservative_work_j += conservative;
        self.ledger.dissipated_j += dissipated;
        self.ledger.work_in_j += (f.engine_nm * mid(F) - f.road_nm * mid(self.vehicle_body)) * h;
    }

    pub(super) fn kinetic_energy_j(&self) -> f64 {
        (0..BODY_COUNT)
            .map(|i| 0.5 * self.inertia[i] * self.omega[i] * self.omega[i])
            .sum()
    }

    pub(super) fn elastic_energy_j(&self) -> f64 {
        let mut e = 0.0;
        for s in &self.shafts {
            e += s.energy_j(&self.theta, 0.0);
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            e += m.contact(self.theta[p], x, xd, false).elastic_energy_j;
        }
        if let Some(axle) = &self.axle {
            e += axle.energy_j(&self.theta, 0.0);
        }
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g != 0 {
                e += self.dog[g - 1].energy_j(&self.theta, self.synchro[shaft].dog_reference_rad);
            }
        }
        e
    }
}
