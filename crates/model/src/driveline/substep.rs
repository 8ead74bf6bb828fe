//! One substep of the integrator, stage by stage: actuators, explicit torques (engine, shafts,
//! tooth contacts, drag, dog teeth, road load), velocities, implicit squeeze films, friction,
//! positions, the energy books, and the contact state for the next substep.

use super::*;
use crate::synchro::cone_torque_bound_nm;

/// The explicit forces of one substep, kept for the energy books.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SubstepForces {
    /// Net torque on each body (N m).
    pub tau: [f64; BODY_COUNT],
    pub engine_nm: f64,
    pub road_nm: f64,
    /// Viscous drag of the oil between each clutch's plates, flywheel to hub (N m).
    pub clutch_oil_nm: [f64; 2],
    pub shaft_damper_nm: [f64; 6],
    pub shaft_spring_nm: [f64; 6],
    /// Contact force that is not the conservative spring (damping, no-pull clamp) (N).
    pub mesh_dissipative_n: [f64; MESH_COUNT],
    /// Conservative spring force of each contact (N).
    pub mesh_elastic_n: [f64; MESH_COUNT],
    /// Torque of the varying stiffness on each pinion (N m).
    pub mesh_stiffness_nm: [f64; MESH_COUNT],
    /// Implicit squeeze-film force of each mesh whose teeth are apart (N).
    pub squeeze_n: [f64; MESH_COUNT],
    /// Drag on each free wheel, gears 1..=6 (N m).
    pub drag_nm: [f64; 6],
    pub dog_damper_nm: [f64; 2],
    pub dog_spring_nm: [f64; 2],
    pub axle_damper_nm: f64,
    pub axle_spring_nm: f64,
}

/// The clutch and cone friction constraints of one substep and their torques.
#[derive(Debug, Clone, Copy)]
pub(super) struct Friction {
    pub bodies: [(usize, usize); 4],
    pub bound_nm: [f64; 4],
    pub torque_nm: [f64; 4],
    pub count: usize,
    /// Constraint of each shaft's cone, `usize::MAX` when it is not pressed.
    pub cone_slot: [usize; 2],
}

impl DriveLine {
    #[inline]
    pub(super) fn substep(
        &mut self,
        inputs: &DriveLineInputs,
        load: f64,
        h: f64,
        totals: &mut TickTotals,
    ) {
        let omega0 = self.omega;
        self.update_actuators(inputs, h);
        let mut f = SubstepForces::default();
        self.add_engine_torque(load, &mut f);
        self.add_clutch_oil_drag(&mut f);
        self.add_shaft_torques(&mut f);
        self.add_contact_forces(h, &mut f, &mut totals.meshes);
        self.add_drag_torques(&mut f);
        self.add_dog_torques(&mut f);
        self.add_axle_torque(&mut f);
        self.add_road_load(inputs.brake, &mut f);
        self.integrate_velocities(h, &f.tau);
        self.apply_squeeze_films(h, &mut f, &mut totals.meshes);
        let friction = self.solve_friction(inputs, &omega0, h);
        self.integrate_positions(h);
        self.account_energy(&omega0, h, &f, &friction, totals);
        self.update_contacts(&mut totals.meshes);
        self.out.engine_torque_nm = f.engine_nm;
        self.out.road_load_nm = f.road_nm;
    }

    /// Clutch clamp forces and synchroniser forks follow their commands.
    #[inline]
    fn update_actuators(&mut self, inputs: &DriveLineInputs, h: f64) {
        for c in 0..2 {
            self.clutches[c].update_actuator(inputs.clutch_force_cmd_n[c], h);
        }
        self.update_synchronisers(inputs, h);
    }

    fn update_synchronisers(&mut self, inputs: &DriveLineInputs, h: f64) {
        for shaft in 0..2 {
            let out = SHAFT_OUTPUT[shaft];
            let was_locked = self.synchro[shaft].engaged_gear();
            let before_ref = self.synchro[shaft].dog_reference_rad;
            let (theta, omega) = (&self.theta, &self.omega);
            let [a, b, c] = &self.synchro_params[shaft];
            self.synchro[shaft].update(
                inputs.synchro[shaft].target_gear,
                inputs.synchro[shaft].fork_force_n,
                &SHAFT_GEARS[shaft],
                [a, b, c],
                |g| omega[wheel(usize::from(g))] - omega[out],
                |g| theta[wheel(usize::from(g))] - theta[out],
                h,
            );
            // Dog teeth sliding apart: their stored energy is lost as heat.
            if was_locked != 0 && self.synchro[shaft].engaged_gear() == 0 {
                let g = usize::from(was_locked);
                self.ledger.dissipated_j += self.dog[g - 1].energy_j(&self.theta, before_ref);
            }
        }
    }

    #[inline]
    fn add_engine_torque(&self, load: f64, f: &mut SubstepForces) {
        f.engine_nm = if self.excitation.engine {
            self.engine.torque_nm(self.theta[F], self.omega[F], load)
        } else {
            0.0
        };
        f.tau[F] += f.engine_nm;
    }

    /// The oil between each clutch's plates drags its hub towards the flywheel's speed.
    #[inline]
    fn add_clutch_oil_drag(&self, f: &mut SubstepForces) {
        for c in 0..2 {
            let hub = CLUTCH_HUB[c];
            let t = self.clutches[c].oil_drag_nm(self.omega[F] - self.omega[hub]);
            f.tau[F] -= t;
            f.tau[hub] += t;
            f.clutch_oil_nm[c] = t;
        }
    }

    #[inline]
    fn add_shaft_torques(&self, f: &mut SubstepForces) {
        for (i, s) in self.shafts.iter().enumerate() {
            let (t, damper) = s.torques_nm(&self.theta, &self.omega, 0.0);
            f.tau[s.a] -= t;
            f.tau[s.b] += t;
            f.shaft_damper_nm[i] = damper;
            f.shaft_spring_nm[i] = t - damper;
        }
    }

    /// Tooth contact forces of the meshes in contact (and of those switching contact by the
    /// discrete gradient).
    #[inline]
    fn add_contact_forces(
        &self,
        h: f64,
        f: &mut SubstepForces,
        ticks: &mut [MeshTick; MESH_COUNT],
    ) {
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            if self.mesh_discrete_gradient[i] {
                let (x, xd) =
                    m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
                if let Some(force) = m.switching_force(self.theta[p], x, xd, h) {
                    f.tau[p] -= force * m.pinion_radius_m;
                    f.tau[w] += force * m.wheel_radius_m;
                    f.mesh_elastic_n[i] = force;
                    ticks[i].record_force(force);
                    continue;
                }
            }
            if self.mesh_flank[i] == Flank::Free {
                continue;
            }
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            let c = m.contact(self.theta[p], x, xd, true);
            f.tau[p] += c.stiffness_torque_nm - c.force_n * m.pinion_radius_m;
            f.tau[w] += c.force_n * m.wheel_radius_m;
            if c.flank != Flank::Free {
                // The part of the force that is not the conservative spring.
                f.mesh_dissipative_n[i] = c.force_n - c.spring_force_n;
                f.mesh_elastic_n[i] = c.spring_force_n;
                f.mesh_stiffness_nm[i] = c.stiffness_torque_nm;
            }
            ticks[i].record_force(c.force_n);
        }
    }

    /// Drag on the wheels that spin free (not locked by their synchroniser).
    #[inline]
    fn add_drag_torques(&self, f: &mut SubstepForces) {
        for g in 1..=6 {
            let shaft = (g - 1) % 2;
            if self.synchro[shaft].engaged_gear() as usize == g {
                continue;
            }
            let t = self.drag.torque_nm(self.omega[wheel(g)]);
            f.tau[wheel(g)] -= t;
            f.drag_nm[g - 1] = t;
        }
    }

    #[inline]
    fn add_dog_torques(&self, f: &mut SubstepForces) {
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g == 0 {
                continue;
            }
            let dog = &self.dog[g - 1];
            let (t, damper) = dog.torques_nm(
                &self.theta,
                &self.omega,
                self.synchro[shaft].dog_reference_rad,
            );
            f.tau[dog.a] -= t;
            f.tau[dog.b] += t;
            f.dog_damper_nm[shaft] = damper;
            f.dog_spring_nm[shaft] = t - damper;
        }
    }

    /// Half-shafts and tyres between D and the vehicle body.
    #[inline]
    fn add_axle_torque(&self, f: &mut SubstepForces) {
        if let Some(axle) = &self.axle {
            let (t, damper) = axle.torques_nm(&self.theta, &self.omega, 0.0);
            f.tau[axle.a] -= t;
            f.tau[axle.b] += t;
            f.axle_damper_nm = damper;
            f.axle_spring_nm = t - damper;
        }
    }

    #[inline]
    fn add_road_load(&self, brake: f64, f: &mut SubstepForces) {
        let body = self.vehicle_body;
        f.road_nm = if self.excitation.road_load {
            self.road.torque_nm(self.omega[body], brake)
        } else {
            0.0
        };
        f.tau[body] -= f.road_nm;
    }

    #[inline]
    fn integrate_velocities(&mut self, h: f64, tau: &[f64; BODY_COUNT]) {
        for i in 0..BODY_COUNT {
            self.omega[i] += h * tau[i] * self.inv_inertia[i];
        }
    }

    /// Oil squeeze film between teeth apart: an implicit damper per mesh.
    #[inline]
    fn apply_squeeze_films(
        &mut self,
        h: f64,
        f: &mut SubstepForces,
        ticks: &mut [MeshTick; MESH_COUNT],
    ) {
        for (i, m) in self.meshes.iter().enumerate() {
            if self.mesh_flank[i] != Flank::Free {
                continue;
            }
            let (p, w) = self.mesh_bodies[i];
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            let force = m.squeeze_film_force_n(x, xd, h);
            self.omega[p] -= m.pinion_radius_m * force * h * self.inv_inertia[p];
            self.omega[w] += m.wheel_radius_m * force * h * self.inv_inertia[w];
            f.squeeze_n[i] = force;
            ticks[i].force_n = force;
        }
    }

    /// Clutch and cone friction: projected Gauss-Seidel within their bounds (clutches from the
    /// slip at the start of the substep).
    #[inline]
    fn solve_friction(
        &mut self,
        inputs: &DriveLineInputs,
        omega0: &[f64; BODY_COUNT],
        h: f64,
    ) -> Friction {
        let mut fr = Friction {
            bodies: [(0, 0); 4],
            bound_nm: [0.0; 4],
            torque_nm: [0.0; 4],
            count: 0,
            cone_slot: [usize::MAX; 2],
        };
        for c in 0..2 {
            fr.bodies[fr.count] = (F, CLUTCH_HUB[c]);
            fr.bound_nm[fr.count] =
                self.clutches[c].torque_bound_nm(omega0[F] - omega0[CLUTCH_HUB[c]]);
            fr.count += 1;
        }
        for shaft in 0..2 {
            let s = &self.synchro[shaft];
            if !s.cone_active {
                continue;
            }
            let slot = SHAFT_GEARS[shaft]
                .iter()
                .position(|&g| g == s.gear)
                .unwrap_or(0);
            fr.bodies[fr.count] = (wheel(usize::from(s.gear)), SHAFT_OUTPUT[shaft]);
            fr.bound_nm[fr.count] = cone_torque_bound_nm(
                &self.synchro_params[shaft][slot],
                inputs.synchro[shaft].fork_force_n,
            );
            fr.cone_slot[shaft] = fr.count;
            fr.count += 1;
        }
        for _ in 0..self.friction_iterations {
            for k in 0..fr.count {
                let (a, b) = fr.bodies[k];
                let bound = fr.bound_nm[k];
                if bound.is_nan() || bound <= 0.0 {
                    continue;
                }
                let slip = self.omega[a] - self.omega[b];
                let w = h * (self.inv_inertia[a] + self.inv_inertia[b]);
                let new = (fr.torque_nm[k] + slip / w).clamp(-bound, bound);
                let d = new - fr.torque_nm[k];
                fr.torque_nm[k] = new;
                self.omega[a] -= d * h * self.inv_inertia[a];
                self.omega[b] += d * h * self.inv_inertia[b];
            }
        }
        fr
    }

    #[inline]
    fn integrate_positions(&mut self, h: f64) {
        for i in 0..BODY_COUNT {
            self.theta[i] += h * self.omega[i];
        }
    }

    /// Contact state for the next substep, and impacts: entries into contact.
    #[inline]
    fn update_contacts(&mut self, ticks: &mut [MeshTick; MESH_COUNT]) {
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            self.mesh_flank[i] = ticks[i].record_substep(
                self.mesh_flank[i],
                x,
                xd,
                m.half_backlash_m,
                m.impact_speed_min_m_s,
            );
        }
    }
}
