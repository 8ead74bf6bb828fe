//! Validation of the plant's parameters: every value the model relies on is checked once, at
//! load, and a bad one is named by its config key.

use super::*;

pub(super) fn err(key: impl Into<String>, message: impl Into<String>) -> ParamError {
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
        non_negative(&k("film_semi_length_m"), self.film_semi_length_m)?;
        positive(&k("min_film_m"), self.min_film_m)?;
        if self.min_film_m >= self.half_backlash_m {
            return Err(err(k("min_film_m"), "must be smaller than half_backlash_m"));
        }
        non_negative(&k("impact_speed_min_m_s"), self.impact_speed_min_m_s)?;
        at_least(
            &k("stiffness_table_points"),
            self.stiffness_table_points as u64,
            16,
        )?;
        at_least(
            &k("squeeze_table_points"),
            self.squeeze_table_points as u64,
            16,
        )
    }
}

impl DragParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        non_negative(&format!("{at}.constant_nm"), self.constant_nm)?;
        non_negative(
            &format!("{at}.viscous_nm_s_rad_per_pa_s"),
            self.viscous_nm_s_rad_per_pa_s,
        )?;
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
        positive(
            &format!("{at}.friction_slip_tolerance_rad_s"),
            self.friction_slip_tolerance_rad_s,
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
        positive(&k("actuator_rate_n_s"), self.actuator_rate_n_s)?;
        positive(&k("running_clearance_m"), self.running_clearance_m)?;
        non_negative(&k("open_drag_max_nm"), self.open_drag_max_nm)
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
        non_negative(&k("blocker_dwell_s"), self.blocker_dwell_s)?;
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
        positive(&k("standstill_speed_rad_s"), self.standstill_speed_rad_s)
    }
}

/// Oil temperatures the viscosity line is trusted over (°C): a DCT fluid's operating range.
const OIL_TEMPERATURE_C: std::ops::RangeInclusive<f64> = -40.0..=150.0;

/// Checks an oil temperature (°C) against the range the viscosity line is trusted over.
pub(crate) fn oil_temperature(key: &str, t: f64) -> Result<(), ParamError> {
    if OIL_TEMPERATURE_C.contains(&t) {
        Ok(())
    } else {
        Err(err(
            key,
            format!("must be within -40..150 degC (the viscosity line's range), got {t}"),
        ))
    }
}

impl OilParams {
    pub fn validate(&self, at: &str) -> Result<(), ParamError> {
        let k = |f: &str| format!("{at}.{f}");
        oil_temperature(&k("temperature_c"), self.temperature_c)?;
        positive(
            &k("kinematic_viscosity_100c_mm2_s"),
            self.kinematic_viscosity_100c_mm2_s,
        )?;
        if self.kinematic_viscosity_40c_mm2_s.is_nan()
            || self.kinematic_viscosity_40c_mm2_s <= self.kinematic_viscosity_100c_mm2_s
        {
            return Err(err(
                k("kinematic_viscosity_40c_mm2_s"),
                "must be above the 100 degC viscosity (oil thins as it warms)",
            ));
        }
        positive(&k("density_15c_kg_m3"), self.density_15c_kg_m3)?;
        non_negative(&k("thermal_expansion_per_k"), self.thermal_expansion_per_k)?;
        if self.thermal_expansion_per_k * 150.0 >= 1.0 {
            return Err(err(k("thermal_expansion_per_k"), "too large for a liquid"));
        }
        Ok(())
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
        self.validate_synchronisers()?;
        for i in 0..self.gears.len() {
            self.validate_gear(i)?;
        }
        self.validate_final_drive_and_shafts()?;
        self.drag.validate("drag")?;
        self.clutch1.validate("clutch1")?;
        self.clutch2.validate("clutch2")?;
        self.engine.validate("engine")?;
        self.vehicle.validate("vehicle")?;
        self.oil.validate("oil")?;
        if let Some(a) = &self.axle {
            positive("axle.vehicle_inertia_kg_m2", a.vehicle_inertia_kg_m2)?;
            positive("axle.stiffness_n_m_rad", a.stiffness_n_m_rad)?;
            non_negative("axle.damping_n_m_s_rad", a.damping_n_m_s_rad)?;
        }
        self.solver.validate("solver")
    }

    /// Each synchroniser valid, and no name twice.
    fn validate_synchronisers(&self) -> Result<(), ParamError> {
        for (i, s) in self.synchronisers.iter().enumerate() {
            s.validate(&format!("synchronisers[{i}]"))?;
            if self.synchronisers[..i].iter().any(|o| o.name == s.name) {
                return Err(err(
                    format!("synchronisers[{i}].name"),
                    format!("`{}` is defined twice", s.name),
                ));
            }
        }
        Ok(())
    }

    /// Gear `i` (g1..g6 in order, on its shaft, with a synchroniser of its own) and its sizes.
    fn validate_gear(&self, i: usize) -> Result<(), ParamError> {
        let g = &self.gears[i];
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
        let want_shaft = if i.is_multiple_of(2) {
            Shaft::Odd
        } else {
            Shaft::Even
        };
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
        Ok(())
    }

    /// `[final_drive]` and `[shafts]`.
    fn validate_final_drive_and_shafts(&self) -> Result<(), ParamError> {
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
        Ok(())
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
        self.oil.validate("oil")?;
        self.drag.validate("drag")?;
        self.solver.validate("solver")?;
        non_negative("stats_from_s", self.stats_from_s)?;
        if self.stats_to_s <= self.stats_from_s {
            return Err(err("stats_to_s", "must be after stats_from_s"));
        }
        Ok(())
    }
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
        non_negative(&format!("{at}.clutch2_force_n"), self.clutch2_force_n)?;
        match self.oil_temperature_c {
            Some(t) => oil_temperature(&format!("{at}.oil_temperature_c"), t),
            None => Ok(()),
        }
    }
}
