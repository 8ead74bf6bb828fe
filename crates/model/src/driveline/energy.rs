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
        let mid: [f64; BODY_COUNT] = std::array::from_fn(|i| 0.5 * (omega0[i] + self.omega[i]));
        // The clutches are the first two constraints, always there (the cones follow).
        for k in 0..friction.count.min(2) {
            let (a, b) = friction.bodies[k];
            let t = friction.torque_nm[k];
            totals.slip_energy_j[k] += t * (mid[a] - mid[b]) * h;
            totals.clutch_torque_nm[k] = t;
        }
        for shaft in 0..2 {
            let slot = friction.cone_slot[shaft];
            totals.cone_torque_nm[shaft] = if slot != usize::MAX {
                friction.torque_nm[slot]
            } else {
                0.0
            };
        }
        // Each book's power is its torques on the bodies times their speeds; heat is the power
        // the dissipative torques take out.
        let (mut heat_w, mut spring_power_w) = (0.0, 0.0);
        for i in 0..BODY_COUNT {
            heat_w -= f.dissipative_nm[i] * mid[i];
            spring_power_w += f.conservative_nm[i] * mid[i];
        }
        self.ledger.conservative_work_j += spring_power_w * h;
        self.ledger.dissipated_j += heat_w * h;
        self.ledger.work_in_j += (f.engine_nm * mid[F] - f.road_nm * mid[self.vehicle_body]) * h;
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
