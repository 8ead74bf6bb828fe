//! The 18-body torsional DCT driveline (paper eq. 1-20, corrected as docs/model.md says): engine and
//! flywheel, two clutches, the odd and even primary shafts with their pinions, six wheels on the
//! secondary shafts with their synchronisers, the final-drive pinions Wo and We, and the
//! differential wheel D carrying the vehicle.
//!
//! Integration: symplectic Euler over whole substeps of the tick. Springs, contacts, drag, the
//! engine and the road load are explicit; the oil squeeze film is implicit per mesh (it is far
//! too stiff for an explicit step near the flanks); clutch and cone friction are solved at
//! velocity level by projected Gauss-Seidel within their Stribeck/Coulomb bounds (a discrete
//! Karnopp model: stick cannot chatter, and both clutches can carry torque in the crossing).

use crate::clutch::Clutch;
use crate::engine::{Engine, EngineController};
use crate::mesh::{Flank, Mesh};
use crate::params::{DriveLineParams, InitialState, SynchroniserParams};
use crate::rattle::MeshTick;
use crate::synchro::{cone_torque_bound_nm, ShaftSynchro, SyncState};
use std::f64::consts::PI;

pub const BODY_COUNT: usize = 18;
pub const MESH_COUNT: usize = 8;
/// Engine and flywheel.
pub const F: usize = 0;
pub const CL1: usize = 1;
pub const CL2: usize = 2;
pub const WO: usize = 15;
pub const WE: usize = 16;
pub const D: usize = 17;
/// Body index of the pinion of gear `g` (1..=6).
pub const fn pinion(g: usize) -> usize {
    2 + g
}
/// Body index of the wheel of gear `g` (1..=6).
pub const fn wheel(g: usize) -> usize {
    8 + g
}
pub const BODY_NAMES: [&str; BODY_COUNT] = [
    "f", "cl1", "cl2", "1p", "2p", "3p", "4p", "5p", "6p", "1s", "2s", "3s", "4s", "5s", "6s",
    "wo", "we", "d",
];
pub const MESH_NAMES: [&str; MESH_COUNT] = ["g1", "g2", "g3", "g4", "g5", "g6", "wo_d", "we_d"];
/// Gears per shaft: odd (clutch 1, Wo) and even (clutch 2, We).
pub const SHAFT_GEARS: [[u8; 3]; 2] = [[1, 3, 5], [2, 4, 6]];
const SHAFT_OUTPUT: [usize; 2] = [WO, WE];
const CLUTCH_HUB: [usize; 2] = [CL1, CL2];

/// Command to one shaft's synchroniser.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SynchroCommand {
    /// Gear to engage on this shaft (0: neutral).
    pub target_gear: u8,
    pub fork_force_n: f64,
}

/// Everything the plant takes in each tick: the TCU's actuator commands and the driver.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveLineInputs {
    /// Clamp-force targets of clutch 1 and 2 (N).
    pub clutch_force_cmd_n: [f64; 2],
    /// Odd shaft, even shaft.
    pub synchro: [SynchroCommand; 2],
    /// Accelerator pedal, 0..1.
    pub pedal: f64,
    /// Brake pedal, 0..1.
    pub brake: f64,
    /// Engine torque reduction requested by the TCU (N m, ≥ 0).
    pub torque_reduction_nm: f64,
}

/// One clutch over one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClutchTick {
    /// Torque from flywheel to hub at the end of the tick (N m).
    pub torque_nm: f64,
    /// Flywheel minus hub speed (rad/s).
    pub slip_rad_s: f64,
    pub clamp_force_n: f64,
    pub stuck: bool,
    /// Energy turned to heat in this tick (J).
    pub slip_energy_j: f64,
}

/// One shaft's synchroniser at the end of a tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct SynchroTick {
    pub state: SyncState,
    pub gear: u8,
    pub engaged_gear: u8,
    pub fork_position_mm: f64,
    pub cone_torque_nm: f64,
    pub command_rejected: bool,
}

/// Cumulative energy bookkeeping (J) since the start of the run.
#[derive(Debug, Clone, Copy, Default)]
pub struct EnergyLedger {
    /// Work of engine, road load and brake on the driveline.
    pub work_in_j: f64,
    /// Heat: dampers, contact damping, squeeze film, drag, clutch and cone slip, dog release.
    pub dissipated_j: f64,
    pub kinetic_j: f64,
    pub elastic_j: f64,
    /// Work of the conservative elements (shaft springs, tooth contact springs, dog springs) on
    /// the bodies; `conservative_work_j + Δelastic_j` is the integrator's energy error.
    pub conservative_work_j: f64,
}

/// What the plant gives out each tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct DriveLineOutputs {
    pub time_s: f64,
    pub speed_rad_s: [f64; BODY_COUNT],
    pub mesh: [MeshTick; MESH_COUNT],
    pub clutch: [ClutchTick; 2],
    pub synchro: [SynchroTick; 2],
    /// Instantaneous crank torque at the end of the tick (N m).
    pub engine_torque_nm: f64,
    /// Mean brake torque the engine ECU would report (N m).
    pub engine_mean_torque_nm: f64,
    pub engine_load: f64,
    /// Torque of both final-drive meshes on D (N m): the gearbox output torque.
    pub output_torque_nm: f64,
    pub road_load_nm: f64,
    pub vehicle_speed_m_s: f64,
    pub oil_temperature_c: f64,
    pub energy: EnergyLedger,
}

/// Which external torques act (free-vibration checks switch them off).
#[derive(Debug, Clone, Copy)]
pub struct Excitation {
    pub engine: bool,
    pub road_load: bool,
}

impl Default for Excitation {
    fn default() -> Self {
        Excitation {
            engine: true,
            road_load: true,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Spring {
    a: usize,
    b: usize,
    k_n_m_rad: f64,
    c_n_m_s_rad: f64,
}

impl Spring {
    fn new(a: usize, b: usize, k: f64, zeta: f64, inertia: &[f64; BODY_COUNT]) -> Spring {
        let j_eq = inertia[a] * inertia[b] / (inertia[a] + inertia[b]);
        Spring {
            a,
            b,
            k_n_m_rad: k,
            c_n_m_s_rad: 2.0 * zeta * (k * j_eq).sqrt(),
        }
    }
}

/// The plant: parameters, state and the `step`.
#[derive(Debug, Clone)]
pub struct DriveLine {
    inertia: [f64; BODY_COUNT],
    inv_inertia: [f64; BODY_COUNT],
    theta: [f64; BODY_COUNT],
    omega: [f64; BODY_COUNT],
    shafts: [Spring; 6],
    meshes: [Mesh; MESH_COUNT],
    mesh_bodies: [(usize, usize); MESH_COUNT],
    mesh_flank: [Flank; MESH_COUNT],
    /// Meshes that switch contact by the discrete gradient (their contact is too short for the
    /// substep to resolve: the final drive's light pinions).
    mesh_discrete_gradient: [bool; MESH_COUNT],
    clutches: [Clutch; 2],
    synchro: [ShaftSynchro; 2],
    synchro_params: [[SynchroniserParams; 3]; 2],
    /// Dog spring and damper per gear 1..=6 (index g − 1).
    dog: [(f64, f64); 6],
    engine: Engine,
    controller: EngineController,
    drag_constant_nm: f64,
    drag_viscous: f64,
    drag_fade_rad_s: f64,
    road: RoadLoad,
    substep_s: f64,
    friction_iterations: u32,
    pub excitation: Excitation,
    ticks: u64,
    tick_s: f64,
    ledger: EnergyLedger,
    out: DriveLineOutputs,
}

#[derive(Debug, Clone, Copy)]
struct RoadLoad {
    /// D speed to vehicle speed (m/s per rad/s).
    speed_per_rad_s: f64,
    rolling_nm: f64,
    aero_nm_per_v2: f64,
    grade_nm: f64,
    max_brake_nm: f64,
    standstill_rad_s: f64,
    oil_temperature_c: f64,
}

impl RoadLoad {
    /// Road load on D (N m, positive opposes forward motion) at D speed and brake pedal.
    #[inline]
    fn torque_nm(&self, omega_d: f64, brake: f64) -> f64 {
        let v = omega_d * self.speed_per_rad_s;
        let fade = omega_d / (omega_d.abs() + self.standstill_rad_s);
        (self.rolling_nm + self.max_brake_nm * brake.clamp(0.0, 1.0)) * fade
            + self.aero_nm_per_v2 * v * v.abs()
            + self.grade_nm
    }
}

#[inline]
fn lerp_mid(a: f64, b: f64) -> f64 {
    0.5 * (a + b)
}

impl DriveLine {
    /// Builds the plant from validated parameters and initial conditions.
    pub fn new(p: &DriveLineParams, init: &InitialState) -> DriveLine {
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
        let inv_inertia = inertia.map(|j| 1.0 / j);
        let z = p.shafts.damping_ratio;
        let s = &p.shafts;
        let shafts = [
            Spring::new(CL1, pinion(5), s.k5p_n_m_rad, z, &inertia),
            Spring::new(pinion(5), pinion(3), s.k35_n_m_rad, z, &inertia),
            Spring::new(pinion(3), pinion(1), s.k13_n_m_rad, z, &inertia),
            Spring::new(CL2, pinion(6), s.k6p_n_m_rad, z, &inertia),
            Spring::new(pinion(6), pinion(4), s.k46_n_m_rad, z, &inertia),
            Spring::new(pinion(4), pinion(2), s.k24_n_m_rad, z, &inertia),
        ];
        let gear_mesh = |i: usize| {
            let g = &p.gears[i];
            Mesh::new(
                &p.mesh,
                g.pinion_pitch_radius_m,
                g.wheel_pitch_radius_m,
                g.pinion_teeth,
                g.pinion_inertia_kg_m2,
                g.wheel_inertia_kg_m2,
            )
        };
        let meshes = [
            gear_mesh(0),
            gear_mesh(1),
            gear_mesh(2),
            gear_mesh(3),
            gear_mesh(4),
            gear_mesh(5),
            Mesh::new(
                &p.mesh,
                fd.wo_pitch_radius_m,
                fd.d_pitch_radius_m,
                fd.wo_teeth,
                fd.wo_inertia_kg_m2,
                fd.d_inertia_kg_m2,
            ),
            Mesh::new(
                &p.mesh,
                fd.we_pitch_radius_m,
                fd.d_pitch_radius_m,
                fd.we_teeth,
                fd.we_inertia_kg_m2,
                fd.d_inertia_kg_m2,
            ),
        ];
        let mesh_discrete_gradient = meshes.each_ref().map(|m| {
            let omega_h = (m.mean_stiffness_n_m / m.equivalent_mass_kg).sqrt() * p.solver.substep_s;
            p.solver
                .discrete_gradient_above_omega_h
                .is_some_and(|limit| omega_h > limit)
        });
        let mut mesh_bodies = [(0, 0); MESH_COUNT];
        for (g, mb) in mesh_bodies.iter_mut().enumerate().take(6) {
            *mb = (pinion(g + 1), wheel(g + 1));
        }
        mesh_bodies[6] = (WO, D);
        mesh_bodies[7] = (WE, D);
        let sync_of = |gear: u8| -> SynchroniserParams {
            let name = &p.gears[usize::from(gear) - 1].synchroniser;
            // Validation guarantees every gear names an existing synchroniser.
            p.synchronisers
                .iter()
                .find(|s| &s.name == name)
                .cloned()
                .unwrap_or_else(|| p.synchronisers[0].clone())
        };
        let synchro_params = SHAFT_GEARS.map(|gears| gears.map(sync_of));
        let mut dog = [(0.0, 0.0); 6];
        for (g, d) in dog.iter_mut().enumerate() {
            let sp = sync_of(g as u8 + 1);
            let out = if g % 2 == 0 { WO } else { WE };
            let j_eq =
                inertia[wheel(g + 1)] * inertia[out] / (inertia[wheel(g + 1)] + inertia[out]);
            *d = (
                sp.dog_stiffness_n_m_rad,
                2.0 * sp.dog_damping_ratio * (sp.dog_stiffness_n_m_rad * j_eq).sqrt(),
            );
        }
        let v = &p.vehicle;
        let to_d = v.wheel_radius_m / v.axle_ratio;
        let road = RoadLoad {
            speed_per_rad_s: to_d,
            rolling_nm: to_d * v.mass_kg * v.gravity_m_s2 * v.rolling_resistance,
            aero_nm_per_v2: to_d * 0.5 * v.air_density_kg_m3 * v.drag_area_m2,
            grade_nm: to_d * v.mass_kg * v.gravity_m_s2 * (v.grade_percent / 100.0).atan().sin(),
            max_brake_nm: v.max_brake_torque_nm / v.axle_ratio,
            standstill_rad_s: v.standstill_speed_rad_s,
            oil_temperature_c: v.oil_temperature_c,
        };
        let mut plant = DriveLine {
            inertia,
            inv_inertia,
            theta: [0.0; BODY_COUNT],
            omega: [0.0; BODY_COUNT],
            shafts,
            meshes,
            mesh_bodies,
            mesh_flank: [Flank::Free; MESH_COUNT],
            mesh_discrete_gradient,
            clutches: [
                Clutch::new(&p.clutch1, init.clutch1_force_n),
                Clutch::new(&p.clutch2, init.clutch2_force_n),
            ],
            synchro: [ShaftSynchro::default(); 2],
            synchro_params,
            dog,
            engine: Engine::new(&p.engine),
            controller: EngineController::default(),
            drag_constant_nm: p.drag.constant_nm,
            drag_viscous: p.drag.viscous_nm_s_rad,
            drag_fade_rad_s: p.drag.fade_speed_rad_s,
            road,
            substep_s: p.solver.substep_s,
            friction_iterations: p.solver.friction_iterations,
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
        let mut tick_meshes = [MeshTick::default(); MESH_COUNT];
        let mut slip_energy = [0.0; 2];
        let mut clutch_torque = [0.0; 2];
        let mut cone_torque = [0.0; 2];
        for _ in 0..substeps {
            self.substep(
                inputs,
                load,
                h,
                &mut tick_meshes,
                &mut slip_energy,
                &mut clutch_torque,
                &mut cone_torque,
            );
        }
        self.ticks += 1;
        self.tick_s = dt_s;
        self.out.mesh = tick_meshes;
        for c in 0..2 {
            self.out.clutch[c].torque_nm = clutch_torque[c];
            self.out.clutch[c].slip_energy_j = slip_energy[c];
            self.out.synchro[c].cone_torque_nm = cone_torque[c];
        }
        self.ledger.kinetic_j = self.kinetic_energy_j();
        self.ledger.elastic_j = self.elastic_energy_j();
        self.fill_outputs(load);
        &self.out
    }

    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn substep(
        &mut self,
        inputs: &DriveLineInputs,
        load: f64,
        h: f64,
        tick_meshes: &mut [MeshTick; MESH_COUNT],
        slip_energy: &mut [f64; 2],
        clutch_torque: &mut [f64; 2],
        cone_torque: &mut [f64; 2],
    ) {
        let omega0 = self.omega;
        for c in 0..2 {
            self.clutches[c].update_actuator(inputs.clutch_force_cmd_n[c], h);
        }
        self.update_synchronisers(inputs, h);

        // Explicit torques at the start of the substep.
        let mut tau = [0.0; BODY_COUNT];
        let engine_nm = if self.excitation.engine {
            self.engine.torque_nm(self.theta[F], self.omega[F], load)
        } else {
            0.0
        };
        tau[F] += engine_nm;
        let mut shaft_damper_nm = [0.0; 6];
        let mut shaft_spring_nm = [0.0; 6];
        for (i, s) in self.shafts.iter().enumerate() {
            let damper = s.c_n_m_s_rad * (self.omega[s.a] - self.omega[s.b]);
            let t = s.k_n_m_rad * (self.theta[s.a] - self.theta[s.b]) + damper;
            tau[s.a] -= t;
            tau[s.b] += t;
            shaft_damper_nm[i] = damper;
            shaft_spring_nm[i] = t - damper;
        }
        let mut mesh_dissipative_n = [0.0; MESH_COUNT];
        let mut mesh_elastic_n = [0.0; MESH_COUNT];
        let mut mesh_stiffness_n = [0.0; MESH_COUNT];
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            if self.mesh_discrete_gradient[i] {
                let (x, xd) =
                    m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
                if let Some(f) = m.switching_force(m.pinion_radius_m * self.theta[p], x, xd, h) {
                    tau[p] -= f * m.pinion_radius_m;
                    tau[w] += f * m.wheel_radius_m;
                    mesh_elastic_n[i] = f;
                    tick_meshes[i].force_n = f;
                    tick_meshes[i].max_contact_force_n =
                        tick_meshes[i].max_contact_force_n.max(f.abs());
                    continue;
                }
            }
            if self.mesh_flank[i] == Flank::Free {
                continue;
            }
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            let c = m.contact(m.pinion_radius_m * self.theta[p], x, xd, true);
            tau[p] += (c.stiffness_force_n - c.force_n) * m.pinion_radius_m;
            tau[w] += c.force_n * m.wheel_radius_m;
            if c.flank != Flank::Free {
                // The part of the force that is not the conservative spring.
                mesh_dissipative_n[i] = c.force_n - c.spring_force_n;
                mesh_elastic_n[i] = c.spring_force_n;
                mesh_stiffness_n[i] = c.stiffness_force_n;
            }
            tick_meshes[i].force_n = c.force_n;
            tick_meshes[i].max_contact_force_n =
                tick_meshes[i].max_contact_force_n.max(c.force_n.abs());
        }
        let mut drag_nm = [0.0; 6];
        for g in 1..=6 {
            let shaft = (g - 1) % 2;
            if self.synchro[shaft].engaged_gear() as usize == g {
                continue;
            }
            let w = self.omega[wheel(g)];
            let t = self.drag_constant_nm * w / (w.abs() + self.drag_fade_rad_s)
                + self.drag_viscous * w;
            tau[wheel(g)] -= t;
            drag_nm[g - 1] = t;
        }
        let mut dog_damper_nm = [0.0; 2];
        let mut dog_spring_nm = [0.0; 2];
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g == 0 {
                continue;
            }
            let (k, c) = self.dog[g - 1];
            let out = SHAFT_OUTPUT[shaft];
            let damper = c * (self.omega[wheel(g)] - self.omega[out]);
            let t = k
                * (self.theta[wheel(g)] - self.theta[out] - self.synchro[shaft].dog_reference_rad)
                + damper;
            tau[wheel(g)] -= t;
            tau[out] += t;
            dog_damper_nm[shaft] = damper;
            dog_spring_nm[shaft] = t - damper;
        }
        let road_nm = if self.excitation.road_load {
            self.road.torque_nm(self.omega[D], inputs.brake)
        } else {
            0.0
        };
        tau[D] -= road_nm;

        for i in 0..BODY_COUNT {
            self.omega[i] += h * tau[i] * self.inv_inertia[i];
        }

        // Oil squeeze film between teeth apart: implicit damper per mesh.
        let mut squeeze_n = [0.0; MESH_COUNT];
        for (i, m) in self.meshes.iter().enumerate() {
            if self.mesh_flank[i] != Flank::Free {
                continue;
            }
            let (p, w) = self.mesh_bodies[i];
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            let s = m.squeeze_coefficient(x, xd);
            let inv_mass = m.pinion_radius_m * m.pinion_radius_m * self.inv_inertia[p]
                + m.wheel_radius_m * m.wheel_radius_m * self.inv_inertia[w];
            let xd_new = xd / (1.0 + inv_mass * s * h);
            let force = s * xd_new;
            self.omega[p] -= m.pinion_radius_m * force * h * self.inv_inertia[p];
            self.omega[w] += m.wheel_radius_m * force * h * self.inv_inertia[w];
            squeeze_n[i] = force;
            tick_meshes[i].force_n = force;
        }

        // Clutch and cone friction: projected Gauss-Seidel within their bounds.
        let mut bodies = [(0usize, 0usize); 4];
        let mut bound = [0.0; 4];
        let mut lambda = [0.0; 4];
        let mut n = 0;
        for c in 0..2 {
            bodies[n] = (F, CLUTCH_HUB[c]);
            bound[n] = self.clutches[c].torque_bound_nm(omega0[F] - omega0[CLUTCH_HUB[c]]);
            n += 1;
        }
        let mut cone_slot = [usize::MAX; 2];
        for shaft in 0..2 {
            let s = &self.synchro[shaft];
            if !s.cone_active {
                continue;
            }
            let slot = SHAFT_GEARS[shaft]
                .iter()
                .position(|&g| g == s.gear)
                .unwrap_or(0);
            bodies[n] = (wheel(usize::from(s.gear)), SHAFT_OUTPUT[shaft]);
            bound[n] = cone_torque_bound_nm(
                &self.synchro_params[shaft][slot],
                inputs.synchro[shaft].fork_force_n,
            );
            cone_slot[shaft] = n;
            n += 1;
        }
        for _ in 0..self.friction_iterations {
            for k in 0..n {
                let (a, b) = bodies[k];
                if bound[k].is_nan() || bound[k] <= 0.0 {
                    continue;
                }
                let slip = self.omega[a] - self.omega[b];
                let w = h * (self.inv_inertia[a] + self.inv_inertia[b]);
                let new = (lambda[k] + slip / w).clamp(-bound[k], bound[k]);
                let d = new - lambda[k];
                lambda[k] = new;
                self.omega[a] -= d * h * self.inv_inertia[a];
                self.omega[b] += d * h * self.inv_inertia[b];
            }
        }

        for i in 0..BODY_COUNT {
            self.theta[i] += h * self.omega[i];
        }

        // Energy: every element's work on the mid-step velocities (exact for the kinetic part).
        let mid = |i: usize| lerp_mid(omega0[i], self.omega[i]);
        let mut dissipated = 0.0;
        for (i, s) in self.shafts.iter().enumerate() {
            dissipated += shaft_damper_nm[i] * (mid(s.a) - mid(s.b)) * h;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let xd_mid = m.pinion_radius_m * mid(p) - m.wheel_radius_m * mid(w);
            dissipated += (mesh_dissipative_n[i] + squeeze_n[i]) * xd_mid * h;
        }
        for g in 1..=6 {
            dissipated += drag_nm[g - 1] * mid(wheel(g)) * h;
        }
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g != 0 {
                dissipated += dog_damper_nm[shaft] * (mid(wheel(g)) - mid(SHAFT_OUTPUT[shaft])) * h;
            }
        }
        for k in 0..n {
            let (a, b) = bodies[k];
            let heat = lambda[k] * (mid(a) - mid(b)) * h;
            dissipated += heat;
            if k < 2 {
                slip_energy[k] += heat;
                clutch_torque[k] = lambda[k];
            }
        }
        for shaft in 0..2 {
            cone_torque[shaft] = if cone_slot[shaft] != usize::MAX {
                lambda[cone_slot[shaft]]
            } else {
                0.0
            };
        }
        let mut conservative = 0.0;
        for (i, s) in self.shafts.iter().enumerate() {
            conservative -= shaft_spring_nm[i] * (mid(s.a) - mid(s.b)) * h;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let xd_mid = m.pinion_radius_m * mid(p) - m.wheel_radius_m * mid(w);
            conservative +=
                (mesh_stiffness_n[i] * m.pinion_radius_m * mid(p) - mesh_elastic_n[i] * xd_mid) * h;
        }
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g != 0 {
                conservative -=
                    dog_spring_nm[shaft] * (mid(wheel(g)) - mid(SHAFT_OUTPUT[shaft])) * h;
            }
        }
        self.ledger.conservative_work_j += conservative;
        self.ledger.dissipated_j += dissipated;
        self.ledger.work_in_j += (engine_nm * mid(F) - road_nm * mid(D)) * h;

        // Contact state for the next substep, and impacts: entries into contact.
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            self.mesh_flank[i] = tick_meshes[i].record_substep(
                self.mesh_flank[i],
                x,
                xd,
                m.half_backlash_m,
                m.impact_speed_min_m_s,
            );
        }
        self.out.engine_torque_nm = engine_nm;
        self.out.road_load_nm = road_nm;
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
                let d = self.theta[wheel(g)] - self.theta[out] - before_ref;
                self.ledger.dissipated_j += 0.5 * self.dog[g - 1].0 * d * d;
            }
        }
    }

    fn kinetic_energy_j(&self) -> f64 {
        (0..BODY_COUNT)
            .map(|i| 0.5 * self.inertia[i] * self.omega[i] * self.omega[i])
            .sum()
    }

    fn elastic_energy_j(&self) -> f64 {
        let mut e = 0.0;
        for s in &self.shafts {
            let d = self.theta[s.a] - self.theta[s.b];
            e += 0.5 * s.k_n_m_rad * d * d;
        }
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let (x, xd) = m.relative(self.theta[p], self.omega[p], self.theta[w], self.omega[w]);
            e += m
                .contact(m.pinion_radius_m * self.theta[p], x, xd, false)
                .elastic_energy_j;
        }
        for shaft in 0..2 {
            let g = usize::from(self.synchro[shaft].engaged_gear());
            if g != 0 {
                let d = self.theta[wheel(g)]
                    - self.theta[SHAFT_OUTPUT[shaft]]
                    - self.synchro[shaft].dog_reference_rad;
                e += 0.5 * self.dog[g - 1].0 * d * d;
            }
        }
        e
    }

    fn fill_outputs(&mut self, load: f64) {
        let o = &mut self.out;
        o.time_s = self.ticks as f64 * self.tick_s;
        o.speed_rad_s = self.omega;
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
        o.vehicle_speed_m_s = self.omega[D] * self.road.speed_per_rad_s;
        o.oil_temperature_c = self.road.oil_temperature_c;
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

    pub fn mesh(&self, i: usize) -> &Mesh {
        &self.meshes[i]
    }

    /// Teeth of the pinion that sets mesh `i`'s frequency (shaft speed × teeth).
    pub fn mesh_pinion_body(&self, i: usize) -> usize {
        self.mesh_bodies[i].0
    }

    /// Sets body speeds and angles directly (free-vibration and energy checks).
    pub fn set_state(&mut self, theta: [f64; BODY_COUNT], omega: [f64; BODY_COUNT]) {
        self.theta = theta;
        self.omega = omega;
        for (i, m) in self.meshes.iter().enumerate() {
            let (p, w) = self.mesh_bodies[i];
            let (x, _) = m.relative(theta[p], omega[p], theta[w], omega[w]);
            let b = m.half_backlash_m;
            self.mesh_flank[i] = if x >= b {
                Flank::Drive
            } else if x <= -b {
                Flank::Back
            } else {
                Flank::Free
            };
        }
        self.ledger = EnergyLedger {
            kinetic_j: self.kinetic_energy_j(),
            elastic_j: self.elastic_energy_j(),
            ..EnergyLedger::default()
        };
        self.out.energy = self.ledger;
    }
}
