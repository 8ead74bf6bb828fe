//! Parameters of the plant, as data. Every value carries its unit in its name; where it comes
//! from is written next to it in the `bench-configs/` files. Nothing here holds a default:
//! a value missing from a config is an error (the loader names the file and key).

use serde::{Deserialize, Serialize};

mod validate;

/// Which secondary shaft a gear sits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shaft {
    /// Inner primary shaft, clutch 1: gears 1, 3, 5; final-drive pinion Wo.
    Odd,
    /// Outer primary shaft, clutch 2: gears 2, 4, 6; final-drive pinion We.
    Even,
}

impl Shaft {
    pub fn index(self) -> usize {
        match self {
            Shaft::Odd => 0,
            Shaft::Even => 1,
        }
    }
}

/// Tooth geometry and stiffness shared by every mesh (docs/model.md, "Gear meshes").
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshCommon {
    pub half_backlash_m: f64,
    pub pressure_angle_deg: f64,
    pub transverse_contact_ratio: f64,
    pub total_contact_ratio: f64,
    pub stiffness_shape_ca: f64,
    pub pair_stiffness_n_m: f64,
    pub contact_damping_ratio: f64,
    pub face_width_m: f64,
    /// Semi-length `a` of the oil film along the flank (eq. 28-29); 0: dry teeth, no film.
    pub film_semi_length_m: f64,
    pub min_film_m: f64,
    /// An entry into contact slower than this is a settling touch, not an impact.
    pub impact_speed_min_m_s: f64,
    /// Entries of the stiffness table over one base pitch (linear interpolation).
    pub stiffness_table_points: usize,
    /// Cells of the squeeze film's table from the minimum film to the whole backlash (cubic
    /// Hermite on √h).
    pub squeeze_table_points: usize,
}

/// One of the six speeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GearParams {
    pub name: String,
    pub shaft: Shaft,
    pub synchroniser: String,
    pub pinion_teeth: u32,
    pub wheel_teeth: u32,
    pub pinion_inertia_kg_m2: f64,
    pub wheel_inertia_kg_m2: f64,
    pub pinion_pitch_radius_m: f64,
    pub wheel_pitch_radius_m: f64,
}

/// The final drive: Wo and We both mesh with the differential wheel D.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FinalDriveParams {
    pub wo_inertia_kg_m2: f64,
    pub we_inertia_kg_m2: f64,
    pub wo_pitch_radius_m: f64,
    pub we_pitch_radius_m: f64,
    pub d_pitch_radius_m: f64,
    pub wo_teeth: u32,
    pub we_teeth: u32,
    pub d_teeth: u32,
    /// Differential wheel with the vehicle reduced to it.
    pub d_inertia_kg_m2: f64,
}

/// Torsional shafts of the two primary shafts (docs/model.md, "Bodies").
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShaftParams {
    pub k13_n_m_rad: f64,
    pub k35_n_m_rad: f64,
    pub k24_n_m_rad: f64,
    pub k46_n_m_rad: f64,
    pub k5p_n_m_rad: f64,
    pub k6p_n_m_rad: f64,
    pub damping_ratio: f64,
}

/// The transmission fluid (docs/model.md, "Oil"): its temperature and the data that give its
/// viscosity at any temperature (Walther, ASTM D341).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OilParams {
    /// Oil temperature of the run (°C); a scenario's `[initial] oil_temperature_c` overrides it.
    pub temperature_c: f64,
    pub kinematic_viscosity_40c_mm2_s: f64,
    pub kinematic_viscosity_100c_mm2_s: f64,
    pub density_15c_kg_m3: f64,
    pub thermal_expansion_per_k: f64,
}

/// Drag on free wheels: bearing and churning (docs/model.md).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragParams {
    pub constant_nm: f64,
    /// Viscous part per unit of oil viscosity: times μ (Pa s) gives N m s/rad.
    pub viscous_nm_s_rad_per_pa_s: f64,
    /// Speed below which the constant part fades out smoothly (no torque at standstill).
    pub fade_speed_rad_s: f64,
}

/// Wet clutch with Stribeck friction and its actuator (docs/model.md, "Clutches").
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClutchParams {
    pub hub_inertia_kg_m2: f64,
    pub mu_static: f64,
    pub mu_0: f64,
    pub mu_inf: f64,
    pub stribeck_speed_rad_s: f64,
    pub stick_band_rad_s: f64,
    pub outer_radius_m: f64,
    pub inner_radius_m: f64,
    pub friction_faces: u32,
    pub max_clamp_force_n: f64,
    pub actuator_lag_s: f64,
    pub actuator_rate_n_s: f64,
    /// Oil gap per friction face of the open clutch: its viscous drag is
    /// `N π μ Δω (Ro⁴ − Ri⁴) / (2 h)`.
    pub running_clearance_m: f64,
    /// Cap on that drag (N m): the film breaks up at high slip; 0: no drag.
    pub open_drag_max_nm: f64,
}

/// One synchroniser (cone, blocker, dog teeth) and its fork.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynchroniserParams {
    pub name: String,
    pub cone_friction: f64,
    pub cone_radius_m: f64,
    pub cone_angle_deg: f64,
    pub blocker_release_speed_rad_s: f64,
    /// Synchronism must hold this long before the blocker ring lets the sleeve through (s).
    pub blocker_dwell_s: f64,
    pub dog_stiffness_n_m_rad: f64,
    pub dog_damping_ratio: f64,
    /// Fork travel from neutral to the blocker ring (cone contact).
    pub blocker_position_mm: f64,
    /// Fork travel from neutral to full dog engagement.
    pub engaged_position_mm: f64,
    /// Fork speed per newton of fork force while it moves freely.
    pub fork_speed_mm_s_per_n: f64,
}

/// Four-cylinder four-stroke engine built from a pressure cycle (docs/model.md, "Engine").
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineParams {
    pub flywheel_inertia_kg_m2: f64,
    pub cylinders: u32,
    pub bore_m: f64,
    pub stroke_m: f64,
    pub conrod_ratio: f64,
    pub compression_ratio: f64,
    pub reciprocating_mass_kg: f64,
    pub intake_pressure_pa: f64,
    pub crankcase_pressure_pa: f64,
    pub polytropic_exponent: f64,
    pub wiebe_start_deg_btdc: f64,
    pub wiebe_duration_deg: f64,
    pub wiebe_a: f64,
    pub wiebe_m: f64,
    /// Mean brake torque at full load, the heat release is scaled to it.
    pub full_load_mean_torque_nm: f64,
    pub friction_nm: f64,
    pub friction_viscous_nm_s_rad: f64,
    pub table_points_per_180_deg: usize,
    pub controller: EngineControllerParams,
}

/// The engine controller: pedal map, idle governor, speed limiter, TCU torque intervention.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineControllerParams {
    pub idle_speed_rpm: f64,
    pub idle_gain_nm_per_rad_s: f64,
    pub idle_integral_nm_per_rad: f64,
    pub limit_speed_rpm: f64,
    pub limit_gain_nm_per_rad_s: f64,
    /// Load follows the request through this lag (intake filling, a few engine cycles).
    pub load_lag_s: f64,
}

/// Vehicle and road load, referred to the differential wheel D (docs/model.md, "Vehicle").
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub wheel_radius_m: f64,
    pub axle_ratio: f64,
    pub rolling_resistance: f64,
    pub air_density_kg_m3: f64,
    pub drag_area_m2: f64,
    pub grade_percent: f64,
    pub gravity_m_s2: f64,
    pub max_brake_torque_nm: f64,
    /// Speed band over which rolling resistance and brake fade to zero at standstill.
    pub standstill_speed_rad_s: f64,
}

/// The differential's output to the vehicle: both half-shafts and tyres as one spring-damper,
/// and the vehicle's inertia behind it, all referred to D (divide wheel-side values by the axle
/// ratio squared). Absent, D carries the vehicle rigidly (the paper).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxleParams {
    pub vehicle_inertia_kg_m2: f64,
    pub stiffness_n_m_rad: f64,
    pub damping_n_m_s_rad: f64,
}

/// Numerical integration.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverParams {
    /// Substep of the explicit integration; the tick is divided into whole substeps.
    pub substep_s: f64,
    /// Projected Gauss-Seidel sweeps over the clutch and cone friction constraints, at most.
    pub friction_iterations: u32,
    /// The sweeps stop once every stuck constraint's slip is within this (rad/s) and every
    /// slipping one still slips against its torque: a further sweep would move only rounding.
    pub friction_slip_tolerance_rad_s: f64,
    /// Meshes whose contact is resolved more coarsely than this (`omega h`, with `omega` the
    /// pair's `sqrt(K_mean / m_eq)`) enter and leave contact by the discrete gradient of the
    /// contact potential (driveline only; absent: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discrete_gradient_above_omega_h: Option<f64>,
}

/// The six-speed DCT driveline: everything the plant needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveLineParams {
    pub mesh: MeshCommon,
    pub gears: Vec<GearParams>,
    pub final_drive: FinalDriveParams,
    pub shafts: ShaftParams,
    pub drag: DragParams,
    pub clutch1: ClutchParams,
    pub clutch2: ClutchParams,
    pub synchronisers: Vec<SynchroniserParams>,
    pub engine: EngineParams,
    pub vehicle: VehicleParams,
    pub oil: OilParams,
    /// Half-shafts, tyres and the vehicle body behind D; `None`: the vehicle is D (rigid).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axle: Option<AxleParams>,
    pub solver: SolverParams,
}

/// The single unloaded pair on the paper's rig (Fig. 3; docs/model.md last section).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigParams {
    pub mesh: MeshCommon,
    pub pinion_teeth: u32,
    pub wheel_teeth: u32,
    pub pinion_pitch_radius_m: f64,
    pub wheel_pitch_radius_m: f64,
    pub wheel_inertia_kg_m2: f64,
    pub mean_speed_rpm: f64,
    pub speed_amplitude_rpm: f64,
    pub fluctuation_hz: f64,
    pub oil: OilParams,
    pub drag: DragParams,
    pub solver: SolverParams,
    /// Statistics window (the paper's figure shows t in [0.5, 2.0] s).
    pub stats_from_s: f64,
    pub stats_to_s: f64,
}

/// A value that breaks the model, with the config key that holds it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("key `{key}`: {message}")]
pub struct ParamError {
    pub key: String,
    pub message: String,
}

/// Where a run starts (scenario `[initial]`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    pub engine_speed_rpm: f64,
    pub vehicle_speed_km_h: f64,
    /// Gear locked on the odd shaft at the start (0: neutral).
    pub odd_gear: u8,
    /// Gear locked on the even shaft at the start (0: neutral).
    pub even_gear: u8,
    pub clutch1_force_n: f64,
    pub clutch2_force_n: f64,
    /// Oil temperature (°C) instead of the plant's `oil.temperature_c` (a cold start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oil_temperature_c: Option<f64>,
}
