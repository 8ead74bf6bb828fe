//! Building the plant from its parameters, and the speeds it starts with.

use super::*;
use crate::oil;
use crate::params::{DriveLineParams, InitialState};
use std::f64::consts::PI;

impl DriveLine {
    /// Builds the plant from validated parameters and initial conditions.
    pub fn new(p: &DriveLineParams, init: &InitialState) -> DriveLine {
        let oil_temperature_c = init.oil_temperature_c.unwrap_or(p.oil.temperature_c);
        let mu = oil::dynamic_viscosity_pa_s(&p.oil, oil_temperature_c);
        let inertia = body_inertias(p);
        let mut inv_inertia = inertia.map(|j| 1.0 / j);
        let axle = p.axle.as_ref().map(|a| TorsionSpring {
            a: D,
            b: V,
            k_n_m_rad: a.stiffness_n_m_rad,
            c_n_m_s_rad: a.damping_n_m_s_rad,
        });
        if axle.is_none() {
            // V is no body of its own: it never moves.
            inv_inertia[V] = 0.0;
        }
        let shafts = shaft_springs(p, &inertia);
        let meshes = build_meshes(p, mu);
        let mesh_discrete_gradient = discrete_gradient_meshes(p, &meshes);
        let synchro_params = SHAFT_GEARS.map(|gears| gears.map(|g| synchroniser_of(p, g)));
        let dog = dog_springs(p, &inertia);
        let mut plant = DriveLine {
            inertia,
            inv_inertia,
            theta: [0.0; BODY_COUNT],
            omega: [0.0; BODY_COUNT],
            shafts,
            meshes,
            mesh_bodies: mesh_bodies(),
            mesh_flank: [Flank::Free; MESH_COUNT],
            mesh_discrete_gradient,
            clutches: [
                Clutch::new(&p.clutch1, init.clutch1_force_n, mu),
                Clutch::new(&p.clutch2, init.clutch2_force_n, mu),
            ],
            synchro: [ShaftSynchro::default(); 2],
            synchro_params,
            dog,
            axle,
            vehicle_body: if axle.is_some() { V } else { D },
            vehicle_omega_before_rad_s: 0.0,
            engine: Engine::new(&p.engine),
            controller: EngineController::default(),
            drag: Drag::new(&p.drag, mu),
            oil_viscosity_pa_s: mu,
            road: RoadLoad::new(&p.vehicle),
            oil_temperature_c,
            substep_s: p.solver.substep_s,
            friction_iterations: p.solver.friction_iterations,
            friction_slip_tolerance_rad_s: p.solver.friction_slip_tolerance_rad_s,
            excitation: Excitation::default(),
            ticks: 0,
            tick_s: 0.0,
            ledger: EnergyLedger::default(),
            out: DriveLineOutputs::default(),
        };
        plant.set_initial_speeds(init);
        plant.ledger.kinetic_j = plant.kinetic_energy_j();
        plant.ledger.elastic_j = plant.elastic_energy_j();
        plant.fill_outputs(0.0);
        plant
    }

    /// Speeds consistent with the engaged gears, the vehicle speed and the engine speed.
    fn set_initial_speeds(&mut self, init: &InitialState) {
        let w_engine = init.engine_speed_rpm * PI / 30.0;
        let w_d = init.vehicle_speed_km_h / 3.6 / self.road.speed_per_rad_s;
        self.omega[F] = w_engine;
        self.omega[D] = w_d;
        if self.axle.is_some() {
            self.omega[V] = w_d;
        }
        let d_r = self.meshes[6].wheel_radius_m;
        self.omega[WO] = w_d * d_r / self.meshes[6].pinion_radius_m;
        self.omega[WE] = w_d * d_r / self.meshes[7].pinion_radius_m;
        let engaged = [init.odd_gear, init.even_gear];
        for shaft in 0..2 {
            let gear = engaged[shaft];
            let primary_speed = if gear != 0 && SHAFT_GEARS[shaft].contains(&gear) {
                let sp = &self.synchro_params[shaft][SHAFT_GEARS[shaft]
                    .iter()
                    .position(|&g| g == gear)
                    .unwrap_or(0)];
                self.synchro[shaft] = ShaftSynchro::locked_on(gear, sp.engaged_position_mm);
                let m = &self.meshes[usize::from(gear) - 1];
                self.omega[SHAFT_OUTPUT[shaft]] * m.wheel_radius_m / m.pinion_radius_m
            } else if self.clutches[shaft].clamp_force_n > 0.0 {
                w_engine
            } else {
                0.0
            };
            self.omega[CLUTCH_HUB[shaft]] = primary_speed;
            for &g in &SHAFT_GEARS[shaft] {
                let g = usize::from(g);
                self.omega[pinion(g)] = primary_speed;
                let m = &self.meshes[g - 1];
                self.omega[wheel(g)] = primary_speed * m.pinion_radius_m / m.wheel_radius_m;
            }
        }
    }
}

/// The six shaft segments of the two input shafts, damped at the shafts' damping ratio.
fn shaft_springs(p: &DriveLineParams, inertia: &[f64; BODY_COUNT]) -> [TorsionSpring; 6] {
    let z = p.shafts.damping_ratio;
    let s = &p.shafts;
    let spring = |a, b, k| TorsionSpring::with_ratio(a, b, k, z, inertia);
    [
        spring(CL1, pinion(5), s.k5p_n_m_rad),
        spring(pinion(5), pinion(3), s.k35_n_m_rad),
        spring(pinion(3), pinion(1), s.k13_n_m_rad),
        spring(CL2, pinion(6), s.k6p_n_m_rad),
        spring(pinion(6), pinion(4), s.k46_n_m_rad),
        spring(pinion(4), pinion(2), s.k24_n_m_rad),
    ]
}

/// Which meshes are stiff enough against the substep (ω h above the solver's limit) to take
/// the discrete-gradient contact update.
fn discrete_gradient_meshes(
    p: &DriveLineParams,
    meshes: &[Mesh; MESH_COUNT],
) -> [bool; MESH_COUNT] {
    meshes.each_ref().map(|m| {
        let omega_h = (m.mean_stiffness_n_m / m.equivalent_mass_kg).sqrt() * p.solver.substep_s;
        p.solver
            .discrete_gradient_above_omega_h
            .is_some_and(|limit| omega_h > limit)
    })
}

/// The (pinion, wheel) bodies of each mesh: the six gears, then Wo-D and We-D.
fn mesh_bodies() -> [(usize, usize); MESH_COUNT] {
    let mut mesh_bodies = [(0, 0); MESH_COUNT];
    for (g, mb) in mesh_bodies.iter_mut().enumerate().take(6) {
        *mb = (pinion(g + 1), wheel(g + 1));
    }
    mesh_bodies[6] = (WO, D);
    mesh_bodies[7] = (WE, D);
    mesh_bodies
}

/// The synchroniser that engages `gear` (1..=6).
fn synchroniser_of(p: &DriveLineParams, gear: u8) -> SynchroniserParams {
    let name = &p.gears[usize::from(gear) - 1].synchroniser;
    // Validation guarantees every gear names an existing synchroniser.
    p.synchronisers
        .iter()
        .find(|s| &s.name == name)
        .cloned()
        .unwrap_or_else(|| p.synchronisers[0].clone())
}

/// The dog-clutch spring between each gear's wheel and its shaft's output pinion.
fn dog_springs(p: &DriveLineParams, inertia: &[f64; BODY_COUNT]) -> [TorsionSpring; 6] {
    std::array::from_fn(|g| {
        let sp = synchroniser_of(p, g as u8 + 1);
        let out = SHAFT_OUTPUT[g % 2];
        TorsionSpring::with_ratio(
            wheel(g + 1),
            out,
            sp.dog_stiffness_n_m_rad,
            sp.dog_damping_ratio,
            inertia,
        )
    })
}

/// Every body's inertia (kg m²), indexed as in `layout.rs`.
fn body_inertias(p: &DriveLineParams) -> [f64; BODY_COUNT] {
    let mut inertia = [0.0; BODY_COUNT];
    inertia[F] = p.engine.flywheel_inertia_kg_m2;
    inertia[CL1] = p.clutch1.hub_inertia_kg_m2;
    inertia[CL2] = p.clutch2.hub_inertia_kg_m2;
    for (i, g) in p.gears.iter().enumerate() {
        inertia[pinion(i + 1)] = g.pinion_inertia_kg_m2;
        inertia[wheel(i + 1)] = g.wheel_inertia_kg_m2;
    }
    let fd = &p.final_drive;
    inertia[WO] = fd.wo_inertia_kg_m2;
    inertia[WE] = fd.we_inertia_kg_m2;
    inertia[D] = fd.d_inertia_kg_m2;
    inertia[V] = p.axle.as_ref().map_or(0.0, |a| a.vehicle_inertia_kg_m2);
    inertia
}

/// The six speed meshes and the final drive's Wo-D and We-D, in oil of viscosity `mu` (Pa s).
fn build_meshes(p: &DriveLineParams, mu: f64) -> [Mesh; MESH_COUNT] {
    let fd = &p.final_drive;
    std::array::from_fn(|i| match i {
        0..=5 => {
            let g = &p.gears[i];
            Mesh::new(
                &p.mesh,
                mu,
                g.pinion_pitch_radius_m,
                g.wheel_pitch_radius_m,
                g.pinion_teeth,
                g.pinion_inertia_kg_m2,
                g.wheel_inertia_kg_m2,
            )
        }
        6 => Mesh::new(
            &p.mesh,
            mu,
            fd.wo_pitch_radius_m,
            fd.d_pitch_radius_m,
            fd.wo_teeth,
            fd.wo_inertia_kg_m2,
            fd.d_inertia_kg_m2,
        ),
        _ => Mesh::new(
            &p.mesh,
            mu,
            fd.we_pitch_radius_m,
            fd.d_pitch_radius_m,
            fd.we_teeth,
            fd.we_inertia_kg_m2,
            fd.d_inertia_kg_m2,
        ),
    })
}
