//! The 18-body torsional DCT driveline (paper eq. 1-20, corrected as docs/model.md says): engine and
//! flywheel, two clutches, the odd and even primary shafts with their pinions, six wheels on the
//! secondary shafts with their synchronisers, the final-drive pinions Wo and We, and the
//! differential wheel D carrying the vehicle.
//!
//! Integration: symplectic Euler over whole substeps of the tick (`substep.rs`, one function per
//! stage). Springs, contacts, drag, the engine and the road load are explicit; the oil squeeze
//! film is implicit per mesh (it is far too stiff for an explicit step near the flanks); clutch
//! and cone friction are solved at velocity level by projected Gauss-Seidel within their
//! Stribeck/Coulomb bounds (a discrete Karnopp model: stick cannot chatter, and both clutches
//! can carry torque in the crossing).

mod build;
mod energy;
mod io;
mod layout;
mod linear;
mod substep;

pub use io::{
    ClutchTick, DriveLineInputs, DriveLineOutputs, EnergyLedger, Excitation, SynchroCommand,
    SynchroTick,
};
pub use layout::*;

use crate::clutch::Clutch;
use crate::drag::Drag;
use crate::engine::{Engine, EngineController};
use crate::lumped::TorsionSpring;
use crate::mesh::{Flank, Mesh};
use crate::params::SynchroniserParams;
use crate::rattle::MeshTick;
use crate::synchro::ShaftSynchro;
use crate::vehicle::RoadLoad;

/// The plant: parameters, state and the `step`.
#[derive(Debug, Clone)]
pub struct DriveLine {
    inertia: [f64; BODY_COUNT],
    inv_inertia: [f64; BODY_COUNT],
    theta: [f64; BODY_COUNT],
    omega: [f64; BODY_COUNT],
    shafts: [TorsionSpring; 6],
    meshes: [Mesh; MESH_COUNT],
    mesh_bodies: [(usize, usize); MESH_COUNT],
    mesh_flank: [Flank; MESH_COUNT],
    /// Meshes that switch contact by the discrete gradient (their contact is too short for the
    /// substep to resolve: the final drive's light pinions).
    mesh_discrete_gradient: [bool; MESH_COUNT],
    clutches: [Clutch; 2],
    synchro: [ShaftSynchro; 2],
    synchro_params: [[SynchroniserParams; 3]; 2],
    /// Dog spring and damper per gear 1..=6 (index g − 1), wheel to its shaft's output.
    dog: [TorsionSpring; 6],
    /// Half-shafts and tyres, D to V; `None`: V is D (the paper's rigid vehicle).
    axle: Option<TorsionSpring>,
    /// The body that carries the vehicle: road load, vehicle speed (V, or D when rigid).
    vehicle_body: usize,
    /// Vehicle-body speed at the start of the tick (rad/s): the tick's mean acceleration.
    vehicle_omega_before_rad_s: f64,
    engine: Engine,
    controller: EngineController,
    drag: Drag,
    road: RoadLoad,
    oil_temperature_c: f64,
    /// Dynamic viscosity of the oil at that temperature (Pa s).
    oil_viscosity_pa_s: f64,
    substep_s: f64,
    friction_iterations: u32,
    /// Slip (rad/s) within which a stuck constraint counts as solved: the sweeps stop there.
    friction_slip_tolerance_rad_s: f64,
    pub excitation: Excitation,
    ticks: u64,
    tick_s: f64,
    ledger: EnergyLedger,
    out: DriveLineOutputs,
}

/// What the substeps of one tick add up for the tick's outputs.
#[derive(Debug, Clone, Copy, Default)]
struct TickTotals {
    meshes: [MeshTick; MESH_COUNT],
    slip_energy_j: [f64; 2],
    clutch_torque_nm: [f64; 2],
    cone_torque_nm: [f64; 2],
}

impl DriveLine {
    /// Advances the plant by one tick of `dt_s`, in whole substeps, and returns its outputs.
    pub fn step(&mut self, inputs: &DriveLineInputs, dt_s: f64) -> &DriveLineOutputs {
        let substeps = ((dt_s / self.substep_s).round() as u32).max(1);
        let h = dt_s / f64::from(substeps);
        let load = if self.excitation.engine {
            self.controller.update(
                &self.engine,
                inputs.pedal,
                inputs.torque_reduction_nm,
                self.omega[F],
                dt_s,
            )
        } else {
            0.0
        };
        let mut totals = TickTotals::default();
        self.vehicle_omega_before_rad_s = self.omega[self.vehicle_body];
        for _ in 0..substeps {
            self.substep(inputs, load, h, &mut totals);
        }
        self.ticks += 1;
        self.tick_s = dt_s;
        self.out.mesh = totals.meshes;
        for c in 0..2 {
            self.out.clutch[c].torque_nm = totals.clutch_torque_nm[c];
            self.out.clutch[c].slip_energy_j = totals.slip_energy_j[c];
            self.out.synchro[c].cone_torque_nm = totals.cone_torque_nm[c];
        }
        self.ledger.kinetic_j = self.kinetic_energy_j();
        self.ledger.elastic_j = self.elastic_energy_j();
        self.fill_outputs(load);
        &self.out
    }

    fn fill_outputs(&mut self, load: f64) {
        let o = &mut self.out;
        o.time_s = self.ticks as f64 * self.tick_s;
        o.speed_rad_s = self.omega;
        o.speed_rad_s[V] = self.omega[self.vehicle_body];
        for c in 0..2 {
            let cl = &self.clutches[c];
            o.clutch[c].clamp_force_n = cl.clamp_force_n;
            o.clutch[c].slip_rad_s = self.omega[F] - self.omega[CLUTCH_HUB[c]];
            o.clutch[c].stuck = o.clutch[c].slip_rad_s.abs() < 1e-2 && cl.clamp_force_n > 0.0;
            let s = &self.synchro[c];
            o.synchro[c].state = s.state;
            o.synchro[c].gear = s.gear;
            o.synchro[c].engaged_gear = s.engaged_gear();
            o.synchro[c].fork_position_mm = s.fork_position_mm;
            o.synchro[c].command_rejected = s.command_rejected;
        }
        o.engine_load = load;
        o.engine_mean_torque_nm = self.engine.mean_torque_nm(self.omega[F], load);
        let mut out_nm = 0.0;
        for i in 6..8 {
            out_nm += o.mesh[i].force_n * self.meshes[i].wheel_radius_m;
        }
        o.output_torque_nm = out_nm;
        o.vehicle_speed_m_s = self.omega[self.vehicle_body] * self.road.speed_per_rad_s;
        o.vehicle_acceleration_m_s2 = if self.tick_s > 0.0 {
            (self.omega[self.vehicle_body] - self.vehicle_omega_before_rad_s)
                * self.road.speed_per_rad_s
                / self.tick_s
        } else {
            0.0
        };
        o.oil_temperature_c = self.oil_temperature_c;
        o.energy = self.ledger;
    }

    pub fn outputs(&self) -> &DriveLineOutputs {
        &self.out
    }

    /// Relative angle positions (rad) of every body; for checks and plots.
    pub fn angles_rad(&self) -> &[f64; BODY_COUNT] {
        &self.theta
    }

    pub fn inertia_kg_m2(&self) -> &[f64; BODY_COUNT] {
        &self.inertia
    }

    /// Dynamic viscosity of the oil (Pa s) at the run's oil temperature.
    pub fn oil_viscosity_pa_s(&self) -> f64 {
        self.oil_viscosity_pa_s
    }

    /// Half-shafts and tyres between D and the vehicle body, if the plant has them.
    pub fn axle(&self) -> Option<&TorsionSpring> {
        self.axle.as_ref()
    }

    pub fn mesh(&self, i: usize) -> &Mesh {
        &self.meshes[i]
    }

    /// Each mesh's equivalent mass along the pitch line (kg), in `MESH_NAMES` order: what the
    /// rattle index weighs impact speeds with.
    pub fn mesh_equivalent_masses_kg(&self) -> [f64; MESH_COUNT] {
        std::array::from_fn(|i| self.meshes[i].equivalent_mass_kg)
    }

    /// Teeth of the pinion that sets mesh `i`'s frequency (shaft speed × teeth).
    pub fn mesh_pinion_body(&self, i: usize) -> usize {
        self.mesh_bodies[i].0
    }

    /// Sets body speeds and angles directly (free-vibration and energy checks).
    pub fn set_state(&mut self, theta: [f64; BODY_COUNT], omega: [f64; BODY_COUNT]) {
        self.theta = theta;
        self.omega = omega;
        if self.axle.is_none() {
            // No vehicle body of its own: it is D.
            self.theta[V] = 0.0;
            self.omega[V] = 0.0;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let (x, _) = m.relative(theta[p], omega[p], theta[w], omega[w]);
            self.mesh_flank[i] = Flank::at(x, m.half_backlash_m);
        }
        self.ledger = EnergyLedger {
            kinetic_j: self.kinetic_energy_j(),
            elastic_j: self.elastic_energy_j(),
            ..EnergyLedger::default()
        };
        self.out.energy = self.ledger;
    }
}
