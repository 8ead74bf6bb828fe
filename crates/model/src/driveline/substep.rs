//! One substep of the integrator, stage by stage: actuators, explicit torques (engine, shafts,
//! tooth contacts, drag, dog teeth, road load), velocities, implicit squeeze films, friction,
//! positions, the energy books, and the contact state for the next substep.

use super::*;
use crate::synchro::cone_torque_bound_nm;

/// The torques of one substep on every body, split the way the energy books need them: their
/// work over the substep on the mid-step velocities is the heat and the springs' work (one dot
/// product each, not a term per element).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct SubstepForces {
    /// Torque of the dampers, drag, contact damping (and the no-pull clamp), squeeze films and
    /// friction on each body (N m). The squeeze films and friction act on the speeds after the
    /// explicit step and are added after it, for the books only.
    pub dissipative_nm: [f64; BODY_COUNT],
    /// Torque of the springs on each body: shafts, teeth (with the varying stiffness), dogs,
    /// axle (N m).
    pub conservative_nm: [f64; BODY_COUNT],
    pub engine_nm: f64,
    pub road_nm: f64,
}

/// A torque `t_nm` between two bodies: `−t` on the first, `+t` on the second.
#[inline]
fn add_pair(book: &mut [f64; BODY_COUNT], (a, b): (usize, usize), t_nm: f64) {
    book[a] -= t_nm;
    book[b] += t_nm;
}

impl SubstepForces {
    /// A spring-damper's torques: `−t` on `a`, `+t` on `b`.
    #[inline]
    fn add_spring(&mut self, s: &TorsionSpring, spring_nm: f64, damper_nm: f64) {
        add_pair(&mut self.conservative_nm, (s.a, s.b), spring_nm);
        add_pair(&mut self.dissipative_nm, (s.a, s.b), damper_nm);
    }

    /// A tooth force along the pitch line: `−F r_p` on the pinion, `+F r_w` on the wheel.
    #[inline]
    fn add_mesh(book: &mut [f64; BODY_COUNT], m: &Mesh, (p, w): (usize, usize), force_n: f64) {
        book[p] -= force_n * m.pinion_radius_m;
        book[w] += force_n * m.wheel_radius_m;
    }
}

/// The clutch and cone friction constraints of one substep and their torques.
#[derive(Debug, Clone, Copy)]
pub(super) struct Friction {
    pub bodies: [(usize, usize); 4],
    pub bound_nm: [f64; 4],
    /// The torque that stops each constraint's slip within the substep, per rad/s of slip.
    pub torque_per_slip: [f64; 4],
    pub torque_nm: [f64; 4],
    pub count: usize,
    /// Constraint of each shaft's cone, `usize::MAX` when it is not pressed.
    pub cone_slot: [usize; 2],
}

impl Friction {
    /// No constraint yet (filled in place: returned by value it was a memmove every substep).
    const NONE: Friction = Friction {
        bodies: [(0, 0); 4],
        bound_nm: [0.0; 4],
        torque_per_slip: [0.0; 4],
        torque_nm: [0.0; 4],
        count: 0,
        cone_slot: [usize::MAX; 2],
    };

    /// Adds a constraint between bodies `a` and `b` with its torque bound; returns its slot.
    #[inline]
    fn push(&mut self, (a, b): (usize, usize), bound_nm: f64, h: f64, inv: &[f64]) -> usize {
        let k = self.count;
        self.bodies[k] = (a, b);
        self.bound_nm[k] = bound_nm;
        self.torque_per_slip[k] = 1.0 / (h * (inv[a] + inv[b]));
        self.count += 1;
        k
    }

    /// Adds each constraint's torque to `book`: `−t` on its first body, `+t` on its second.
    #[inline]
    fn add_torques(&self, book: &mut [f64; BODY_COUNT]) {
        for k in 0..self.count {
            add_pair(book, self.bodies[k], self.torque_nm[k]);
        }
    }

    /// Whether constraint `k` can carry torque (a NaN bound never does).
    #[inline]
    fn active(&self, k: usize) -> bool {
        self.bound_nm[k] > 0.0
    }

    /// Whether another sweep would leave every constraint as it is, up to `tolerance_rad_s`: each
    /// one inside its bound has (nearly) no slip left, each one at its bound still slips the
    /// way that holds it there. No division: the check costs far less than the sweep.
    #[inline]
    fn settled(&self, omega: &[f64; BODY_COUNT], tolerance_rad_s: f64) -> bool {
        (0..self.count).all(|k| {
            if !self.active(k) {
                return true;
            }
            let (a, b) = self.bodies[k];
            let slip = omega[a] - omega[b];
            let (torque, bound) = (self.torque_nm[k], self.bound_nm[k]);
            if torque >= bound {
                slip >= -tolerance_rad_s
            } else if torque <= -bound {
                slip <= tolerance_rad_s
            } else {
                slip.abs() <= tolerance_rad_s
            }
        })
    }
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
        self.integrate_velocities(h, &f);
        self.apply_squeeze_films(h, &mut f, &mut totals.meshes);
        let mut friction = Friction::NONE;
        self.solve_friction(inputs, &omega0, h, &mut friction);
        friction.add_torques(&mut f.dissipative_nm);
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
    }

    /// The oil between each clutch's plates drags its hub towards the flywheel's speed.
    #[inline]
    fn add_clutch_oil_drag(&self, f: &mut SubstepForces) {
        for c in 0..2 {
            let hub = CLUTCH_HUB[c];
            let t = self.clutches[c].oil_drag_nm(self.omega[F] - self.omega[hub]);
            add_pair(&mut f.dissipative_nm, (F, hub), t);
        }
    }

    #[inline]
    fn add_shaft_torques(&self, f: &mut SubstepForces) {
        for s in &self.shafts {
            let (spring, damper) = s.torques_nm(&self.theta, &self.omega, 0.0);
            f.add_spring(s, spring, damper);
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
                    SubstepForces::add_mesh(&mut f.conservative_nm, m, (p, w), force);
                    ticks[i].record_force(force);
                    continue;
                }
            }
            if self.mesh_flank[i] == Flank::Free {
                continue;
            }
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            let c = m.contact(self.theta[p], x, xd, true);
            if c.flank != Flank::Free {
                f.conservative_nm[p] += c.stiffness_torque_nm;
                SubstepForces::add_mesh(&mut f.conservative_nm, m, (p, w), c.spring_force_n);
                // The part of the force that is not the conservative spring.
                let damping_n = c.force_n - c.spring_force_n;
                SubstepForces::add_mesh(&mut f.dissipative_nm, m, (p, w), damping_n);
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
            f.dissipative_nm[wheel(g)] -= t;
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
            let (spring, damper) = dog.torques_nm(
                &self.theta,
                &self.omega,
                self.synchro[shaft].dog_reference_rad,
            );
            f.add_spring(dog, spring, damper);
        }
    }

    /// Half-shafts and tyres between D and the vehicle body.
    #[inline]
    fn add_axle_torque(&self, f: &mut SubstepForces) {
        if let Some(axle) = &self.axle {
            let (spring, damper) = axle.torques_nm(&self.theta, &self.omega, 0.0);
            f.add_spring(axle, spring, damper);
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
    }

    /// The explicit step of every speed under the explicit torques.
    #[inline]
    fn integrate_velocities(&mut self, h: f64, f: &SubstepForces) {
        let mut tau: [f64; BODY_COUNT] =
            std::array::from_fn(|i| f.conservative_nm[i] + f.dissipative_nm[i]);
        tau[F] += f.engine_nm;
        tau[self.vehicle_body] -= f.road_nm;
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
            // The constant factors first: only one multiply waits for the force.
            self.omega[p] -= force * (m.pinion_radius_m * h * self.inv_inertia[p]);
            self.omega[w] += force * (m.wheel_radius_m * h * self.inv_inertia[w]);
            SubstepForces::add_mesh(&mut f.dissipative_nm, m, (p, w), force);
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
        fr: &mut Friction,
    ) {
        for c in 0..2 {
            let bound = self.clutches[c].torque_bound_nm(omega0[F] - omega0[CLUTCH_HUB[c]]);
            fr.push((F, CLUTCH_HUB[c]), bound, h, &self.inv_inertia);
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
            let bound = cone_torque_bound_nm(
                &self.synchro_params[shaft][slot],
                inputs.synchro[shaft].fork_force_n,
            );
            let bodies = (wheel(usize::from(s.gear)), SHAFT_OUTPUT[shaft]);
            fr.cone_slot[shaft] = fr.push(bodies, bound, h, &self.inv_inertia);
        }
        // Sweep until every constraint holds: a stuck one within the tolerance of zero slip, a
        // slipping one still slipping the way its torque opposes. Usually one sweep does (one
        // clutch carries, or the other's bound is far from its slip torque); a further sweep
        // would move only rounding. At most `friction_iterations`.
        for sweep in 0..self.friction_iterations {
            if sweep > 0 && fr.settled(&self.omega, self.friction_slip_tolerance_rad_s) {
                break;
            }
            for k in 0..fr.count {
                if !fr.active(k) {
                    continue;
                }
                let (a, b) = fr.bodies[k];
                let bound = fr.bound_nm[k];
                let slip = self.omega[a] - self.omega[b];
                let new = (fr.torque_nm[k] + slip * fr.torque_per_slip[k]).clamp(-bound, bound);
                let d = new - fr.torque_nm[k];
                fr.torque_nm[k] = new;
                self.omega[a] -= d * (h * self.inv_inertia[a]);
                self.omega[b] += d * (h * self.inv_inertia[b]);
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Clutch 1 (F to its hub) with a bound of 100 N m carrying `torque_nm`, and speeds giving
    /// it `slip_rad_s`.
    fn clutch_one(torque_nm: f64, slip_rad_s: f64) -> (Friction, [f64; BODY_COUNT]) {
        let mut fr = Friction::NONE;
        let inv = [1.0; BODY_COUNT];
        fr.push((F, CL1), 100.0, 5e-6, &inv);
        fr.torque_nm[0] = torque_nm;
        let mut omega = [0.0; BODY_COUNT];
        omega[F] = 300.0 + slip_rad_s;
        omega[CL1] = 300.0;
        (fr, omega)
    }

    #[test]
    fn a_stuck_clutch_is_settled_only_within_the_tolerance() {
        let tol = 1e-9;
        for slip in [0.5e-9, -0.5e-9] {
            let (fr, omega) = clutch_one(40.0, slip);
            assert!(fr.settled(&omega, tol), "slip {slip} within the tolerance");
        }
        let (fr, omega) = clutch_one(40.0, 2e-9);
        assert!(
            !fr.settled(&omega, tol),
            "slip above the tolerance: sweep again"
        );
    }

    #[test]
    fn a_slipping_clutch_is_settled_while_it_slips_against_its_torque() {
        let tol = 1e-9;
        // At its upper bound, slipping forwards: the bound holds it.
        let (fr, omega) = clutch_one(100.0, 5.0);
        assert!(fr.settled(&omega, tol));
        // At its upper bound but the slip has turned: it would leave the bound.
        let (fr, omega) = clutch_one(100.0, -1e-3);
        assert!(!fr.settled(&omega, tol));
        // At its lower bound, slipping backwards, and the same turned.
        let (fr, omega) = clutch_one(-100.0, -5.0);
        assert!(fr.settled(&omega, tol));
        let (fr, omega) = clutch_one(-100.0, 1e-3);
        assert!(!fr.settled(&omega, tol));
    }

    #[test]
    fn a_constraint_that_cannot_carry_torque_never_asks_for_a_sweep() {
        let (mut fr, omega) = clutch_one(0.0, 50.0);
        for bound in [0.0, f64::NAN] {
            fr.bound_nm[0] = bound;
            assert!(fr.settled(&omega, 1e-9), "bound {bound}");
        }
    }
}
