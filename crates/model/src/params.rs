//! Parameters of the plant, as data. Every value carries its unit in its name; where it comes
//! from is written next to it in the `bench-configs/` files. Nothing here holds a default:
//! a value missing from a config is an error (the loader names the file and key).

use serde::{Deserialize, Serialize};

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
    pub oil_viscosity_pa_s: f64,
    pub film_semi_length_m: f64,
    pub min_film_m: f64,
    /// An entry into contact slower than this is a settling touch, not an impact.
    pub impact_speed_min_m_s: f64,
    /// Entries of the stiffness table over one base pitch (linear interpolation).
    pub stiffness_table_points: usize,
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

/// Drag on free wheels: bearing and churning (docs/model.md).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragParams {
    pub constant_nm: f64,
    pub viscous_nm_s_rad: f64,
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
    pub oil_temperature_c: f64,
}

/// Numerical integration.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverParams {
    /// Substep of the explicit integration; the tick is divided into whole substeps.
    pub substep_s: f64,
    /// Projected Gauss-Seidel sweeps over the clutch and cone friction constraints.
    pub friction_iterations: u32,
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

fn err(key: impl Into<String>, message: impl Into<String>) -> ParamError {
    ParamError {
        key: key.into(),
        message: message.into(),
    }
}

fn positive(key: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be a positive number, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(err(key, format!("must be zero or positive, got {v}")))
    }
}

fn finite(key: &str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(err(key, format!("must be a finite number, got {v}")))
    }
}

fn at_least(key: &str, v: u64, min: u64) -> Result<(), ParamError> {
    if v >= min {
        Ok(())
    } else {
        Err(err(key, format!("must be at least {min}, got {v}")))
    }
}

impl MeshCommon {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        let k = |f: &str| format!("{at}.{f}");
        positive(&k("half_backlash_m"), self.half_backlash_m)?;
        positive(&k("pressure_angle_deg"), self.pressure_angle_deg)?;
        if self.pressure_angle_deg >= 45.0 {
            return Err(err(k("pressure_angle_deg"), "must be below 45 degrees"));
        }
        positive(
            &k("transverse_contact_ratio"),
            self.transverse_contact_ratio,
        )?;
        positive(&k("total_contact_ratio"), self.total_contact_ratio)?;
        if self.total_contact_ratio < 1.0 {
            return Err(err(
                k("total_contact_ratio"),
                "must be at least 1 (continuous contact)",
            ));
        }
        finite(&k("stiffness_shape_ca"), self.stiffness_shape_ca)?;
        if self.stiffness_shape_ca > 0.0 {
            return Err(err(
                k("stiffness_shape_ca"),
                "must be zero or negative (stiffness falls towards the tooth ends)",
            ));
        }
        positive(&k("pair_stiffness_n_m"), self.pair_stiffness_n_m)?;
        non_negative(&k("contact_damping_ratio"), self.contact_damping_ratio)?;
        positive(&k("face_width_m"), self.face_width_m)?;
        non_negative(&k("oil_viscosity_pa_s"), self.oil_viscosity_pa_s)?;
        positive(&k("film_semi_length_m"), self.film_semi_length_m)?;
        positive(&k("min_film_m"), self.min_film_m)?;
        if self.min_film_m >= self.half_backlash_m {
            return Err(err(k("min_film_m"), "must be smaller than half_backlash_m"));
        }
        non_negative(&k("impact_speed_min_m_s"), self.impact_speed_min_m_s)?;
        at_least(
            &k("stiffness_table_points"),
            self.stiffness_table_points as u64,
            16,
        )
    }
}

impl DragParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        non_negative(&format!("{at}.constant_nm"), self.constant_nm)?;
        non_negative(&format!("{at}.viscous_nm_s_rad"), self.viscous_nm_s_rad)?;
        positive(&format!("{at}.fade_speed_rad_s"), self.fade_speed_rad_s)
    }
}

impl SolverParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        positive(&format!("{at}.substep_s"), self.substep_s)?;
        at_least(
            &format!("{at}.friction_iterations"),
            self.friction_iterations as u64,
            1,
        )?;
        if let Some(v) = self.discrete_gradient_above_omega_h {
            positive(&format!("{at}.discrete_gradient_above_omega_h"), v)?;
        }
        Ok(())
    }
}

impl ClutchParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        let k = |f: &str| format!("{at}.{f}");
        positive(&k("hub_inertia_kg_m2"), self.hub_inertia_kg_m2)?;
        positive(&k("mu_static"), self.mu_static)?;
        positive(&k("mu_0"), self.mu_0)?;
        positive(&k("mu_inf"), self.mu_inf)?;
        if self.mu_0 > self.mu_static || self.mu_inf > self.mu_static {
            return Err(err(k("mu_static"), "must be at least mu_0 and mu_inf"));
        }
        positive(&k("stribeck_speed_rad_s"), self.stribeck_speed_rad_s)?;
        positive(&k("stick_band_rad_s"), self.stick_band_rad_s)?;
        positive(&k("inner_radius_m"), self.inner_radius_m)?;
        positive(&k("outer_radius_m"), self.outer_radius_m)?;
        if self.outer_radius_m <= self.inner_radius_m {
            return Err(err(
                k("outer_radius_m"),
                "must be larger than inner_radius_m",
            ));
        }
        at_least(&k("friction_faces"), self.friction_faces as u64, 1)?;
        positive(&k("max_clamp_force_n"), self.max_clamp_force_n)?;
        positive(&k("actuator_lag_s"), self.actuator_lag_s)?;
        positive(&k("actuator_rate_n_s"), self.actuator_rate_n_s)
    }
}

impl SynchroniserParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        let k = |f: &str| format!("{at}.{f}");
        positive(&k("cone_friction"), self.cone_friction)?;
        positive(&k("cone_radius_m"), self.cone_radius_m)?;
        positive(&k("cone_angle_deg"), self.cone_angle_deg)?;
        if self.cone_angle_deg >= 90.0 {
            return Err(err(k("cone_angle_deg"), "must be below 90 degrees"));
        }
        positive(
            &k("blocker_release_speed_rad_s"),
            self.blocker_release_speed_rad_s,
        )?;
        positive(&k("dog_stiffness_n_m_rad"), self.dog_stiffness_n_m_rad)?;
        non_negative(&k("dog_damping_ratio"), self.dog_damping_ratio)?;
        positive(&k("blocker_position_mm"), self.blocker_position_mm)?;
        if self.engaged_position_mm <= self.blocker_position_mm {
            return Err(err(
                k("engaged_position_mm"),
                "must be larger than blocker_position_mm",
            ));
        }
        positive(&k("fork_speed_mm_s_per_n"), self.fork_speed_mm_s_per_n)
    }
}

impl EngineParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        let k = |f: &str| format!("{at}.{f}");
        positive(&k("flywheel_inertia_kg_m2"), self.flywheel_inertia_kg_m2)?;
        if self.cylinders != 4 {
            return Err(err(
                k("cylinders"),
                format!(
                    "only the four-cylinder engine of the paper is modelled, got {}",
                    self.cylinders
                ),
            ));
        }
        positive(&k("bore_m"), self.bore_m)?;
        positive(&k("stroke_m"), self.stroke_m)?;
        positive(&k("conrod_ratio"), self.conrod_ratio)?;
        if self.conrod_ratio >= 1.0 {
            return Err(err(
                k("conrod_ratio"),
                "crank radius over con-rod length must be below 1",
            ));
        }
        if self.compression_ratio.is_nan() || self.compression_ratio <= 1.0 {
            return Err(err(k("compression_ratio"), "must be above 1"));
        }
        non_negative(&k("reciprocating_mass_kg"), self.reciprocating_mass_kg)?;
        positive(&k("intake_pressure_pa"), self.intake_pressure_pa)?;
        non_negative(&k("crankcase_pressure_pa"), self.crankcase_pressure_pa)?;
        if self.polytropic_exponent.is_nan() || self.polytropic_exponent <= 1.0 {
            return Err(err(k("polytropic_exponent"), "must be above 1"));
        }
        finite(&k("wiebe_start_deg_btdc"), self.wiebe_start_deg_btdc)?;
        positive(&k("wiebe_duration_deg"), self.wiebe_duration_deg)?;
        positive(&k("wiebe_a"), self.wiebe_a)?;
        non_negative(&k("wiebe_m"), self.wiebe_m)?;
        positive(
            &k("full_load_mean_torque_nm"),
            self.full_load_mean_torque_nm,
        )?;
        non_negative(&k("friction_nm"), self.friction_nm)?;
        non_negative(
            &k("friction_viscous_nm_s_rad"),
            self.friction_viscous_nm_s_rad,
        )?;
        at_least(
            &k("table_points_per_180_deg"),
            self.table_points_per_180_deg as u64,
            36,
        )?;
        let c = &self.controller;
        let kc = |f: &str| format!("{at}.controller.{f}");
        positive(&kc("idle_speed_rpm"), c.idle_speed_rpm)?;
        non_negative(&kc("idle_gain_nm_per_rad_s"), c.idle_gain_nm_per_rad_s)?;
        non_negative(&kc("idle_integral_nm_per_rad"), c.idle_integral_nm_per_rad)?;
        if c.limit_speed_rpm <= c.idle_speed_rpm {
            return Err(err(kc("limit_speed_rpm"), "must be above idle_speed_rpm"));
        }
        non_negative(&kc("limit_gain_nm_per_rad_s"), c.limit_gain_nm_per_rad_s)?;
        positive(&kc("load_lag_s"), c.load_lag_s)
    }
}

impl VehicleParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        let k = |f: &str| format!("{at}.{f}");
        positive(&k("mass_kg"), self.mass_kg)?;
        positive(&k("wheel_radius_m"), self.wheel_radius_m)?;
        positive(&k("axle_ratio"), self.axle_ratio)?;
        non_negative(&k("rolling_resistance"), self.rolling_resistance)?;
        non_negative(&k("air_density_kg_m3"), self.air_density_kg_m3)?;
        non_negative(&k("drag_area_m2"), self.drag_area_m2)?;
        finite(&k("grade_percent"), self.grade_percent)?;
        positive(&k("gravity_m_s2"), self.gravity_m_s2)?;
        non_negative(&k("max_brake_torque_nm"), self.max_brake_torque_nm)?;
        positive(&k("standstill_speed_rad_s"), self.standstill_speed_rad_s)?;
        finite(&k("oil_temperature_c"), self.oil_temperature_c)
    }
}

impl DriveLineParams {
    /// Checks every value the model relies on; the error names the offending key.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.mesh.validate("mesh")?;
        if self.gears.len() != 6 {
            return Err(err(
                "gears",
                format!("the DCT has six speeds, got {} entries", self.gears.len()),
            ));
        }
        for (i, s) in self.synchronisers.iter().enumerate() {
            s.validate(&format!("synchronisers[{i}]"))?;
            if self.synchronisers[..i].iter().any(|o| o.name == s.name) {
                return Err(err(
                    format!("synchronisers[{i}].name"),
                    format!("`{}` is defined twice", s.name),
                ));
            }
        }
        for (i, g) in self.gears.iter().enumerate() {
            let k = |f: &str| format!("gears[{i}].{f}");
            let expected = format!("g{}", i + 1);
            if g.name != expected {
                return Err(err(
                    k("name"),
                    format!(
                        "gears are listed in order g1..g6: expected `{expected}`, got `{}`",
                        g.name
                    ),
                ));
            }
            let want_shaft = if i % 2 == 0 { Shaft::Odd } else { Shaft::Even };
            if g.shaft != want_shaft {
                return Err(err(
                    k("shaft"),
                    format!(
                        "{} sits on the {:?} shaft in this layout",
                        g.name, want_shaft
                    )
                    .to_lowercase(),
                ));
            }
            if !self.synchronisers.iter().any(|s| s.name == g.synchroniser) {
                return Err(err(
                    k("synchroniser"),
                    format!(
                        "names no synchroniser: `{}` is not in [[synchronisers]]",
                        g.synchroniser
                    ),
                ));
            }
            if self.gears[..i]
                .iter()
                .any(|o| o.synchroniser == g.synchroniser)
            {
                return Err(err(
                    k("synchroniser"),
                    format!("`{}` already serves another gear", g.synchroniser),
                ));
            }
            at_least(&k("pinion_teeth"), g.pinion_teeth as u64, 5)?;
            at_least(&k("wheel_teeth"), g.wheel_teeth as u64, 5)?;
            positive(&k("pinion_inertia_kg_m2"), g.pinion_inertia_kg_m2)?;
            positive(&k("wheel_inertia_kg_m2"), g.wheel_inertia_kg_m2)?;
            positive(&k("pinion_pitch_radius_m"), g.pinion_pitch_radius_m)?;
            positive(&k("wheel_pitch_radius_m"), g.wheel_pitch_radius_m)?;
        }
        let f = &self.final_drive;
        positive("final_drive.wo_inertia_kg_m2", f.wo_inertia_kg_m2)?;
        positive("final_drive.we_inertia_kg_m2", f.we_inertia_kg_m2)?;
        positive("final_drive.wo_pitch_radius_m", f.wo_pitch_radius_m)?;
        positive("final_drive.we_pitch_radius_m", f.we_pitch_radius_m)?;
        positive("final_drive.d_pitch_radius_m", f.d_pitch_radius_m)?;
        positive("final_drive.d_inertia_kg_m2", f.d_inertia_kg_m2)?;
        at_least("final_drive.wo_teeth", f.wo_teeth as u64, 5)?;
        at_least("final_drive.we_teeth", f.we_teeth as u64, 5)?;
        at_least("final_drive.d_teeth", f.d_teeth as u64, 5)?;
        let s = &self.shafts;
        positive("shafts.k13_n_m_rad", s.k13_n_m_rad)?;
        positive("shafts.k35_n_m_rad", s.k35_n_m_rad)?;
        positive("shafts.k24_n_m_rad", s.k24_n_m_rad)?;
        positive("shafts.k46_n_m_rad", s.k46_n_m_rad)?;
        positive("shafts.k5p_n_m_rad", s.k5p_n_m_rad)?;
        positive("shafts.k6p_n_m_rad", s.k6p_n_m_rad)?;
        non_negative("shafts.damping_ratio", s.damping_ratio)?;
        self.drag.validate("drag")?;
        self.clutch1.validate("clutch1")?;
        self.clutch2.validate("clutch2")?;
        self.engine.validate("engine")?;
        self.vehicle.validate("vehicle")?;
        self.solver.validate("solver")
    }
}

impl RigParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        self.mesh.validate("mesh")?;
        at_least("pinion_teeth", self.pinion_teeth as u64, 5)?;
        at_least("wheel_teeth", self.wheel_teeth as u64, 5)?;
        positive("pinion_pitch_radius_m", self.pinion_pitch_radius_m)?;
        positive("wheel_pitch_radius_m", self.wheel_pitch_radius_m)?;
        positive("wheel_inertia_kg_m2", self.wheel_inertia_kg_m2)?;
        finite("mean_speed_rpm", self.mean_speed_rpm)?;
        non_negative("speed_amplitude_rpm", self.speed_amplitude_rpm)?;
        non_negative("fluctuation_hz", self.fluctuation_hz)?;
        self.drag.validate("drag")?;
        self.solver.validate("solver")?;
        non_negative("stats_from_s", self.stats_from_s)?;
        if self.stats_to_s <= self.stats_from_s {
            return Err(err("stats_to_s", "must be after stats_from_s"));
        }
        Ok(())
    }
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
}

impl InitialState {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        non_negative(&format!("{at}.engine_speed_rpm"), self.engine_speed_rpm)?;
        non_negative(&format!("{at}.vehicle_speed_km_h"), self.vehicle_speed_km_h)?;
        if ![0, 1, 3, 5].contains(&self.odd_gear) {
            return Err(err(
                format!("{at}.odd_gear"),
                format!("must be 0, 1, 3 or 5, got {}", self.odd_gear),
            ));
        }
        if ![0, 2, 4, 6].contains(&self.even_gear) {
            return Err(err(
                format!("{at}.even_gear"),
                format!("must be 0, 2, 4 or 6, got {}", self.even_gear),
            ));
        }
        non_negative(&format!("{at}.clutch1_force_n"), self.clutch1_force_n)?;
        non_negative(&format!("{at}.clutch2_force_n"), self.clutch2_force_n)
    }
}
