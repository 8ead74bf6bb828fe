//! A scenario: which plant, which TCU, the driver over time, the run's length and rate, and
//! how rattle is classified. Files it names are resolved relative to the scenario file.

use crate::driver::DriverProfile;
use crate::load::{load_toml_from, parse_toml, ConfigError, FileSources, Sources};
use dct_model::rattle::RattleThresholds;
use dct_model::{DriveLineParams, InitialState, ParamError, RigParams};
use dct_tcu::{ShiftStrategy, TcuConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Where the TCU runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TcuKind {
    /// The reference TCU inside the bench process.
    Builtin,
    /// A TCU on a CAN interface.
    External,
}

/// Who keeps the run's time (`[tcu] clock`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TcuClock {
    /// Real time: the executive paces ticks on the wall clock, the TCU runs on its own.
    #[default]
    Wall,
    /// Virtual time: the bench is the time master and the TCU steps when told
    /// (docs/bus.md, "Virtual time").
    Virtual,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TcuSection {
    pub kind: TcuKind,
    /// Overrides the calibration's strategy.
    #[serde(default)]
    pub strategy: Option<ShiftStrategy>,
    /// CAN interface of an external TCU.
    #[serde(default)]
    pub interface: Option<String>,
    /// `"wall"` (default) or `"virtual"`: what `dct-bench run` uses without `--clock`.
    #[serde(default)]
    pub clock: TcuClock,
}

/// The scenario file as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Driveline parameters (a DCT scenario).
    #[serde(default)]
    pub plant: Option<PathBuf>,
    /// Rig parameters (a single-pair rig scenario), instead of `plant`.
    #[serde(default)]
    pub rig: Option<PathBuf>,
    #[serde(default)]
    pub tcu_config: Option<PathBuf>,
    pub duration_s: f64,
    pub rate_hz: f64,
    #[serde(default)]
    pub tcu: Option<TcuSection>,
    #[serde(default)]
    pub initial: Option<InitialState>,
    #[serde(default)]
    pub driver: DriverProfile,
    pub rattle: RattleThresholds,
    /// `[quality]`: shift-quality and oscillation measurement, keys over the shipped
    /// defaults of bench-configs/quality.toml (all optional).
    #[serde(default)]
    pub quality: Option<toml::Table>,
    /// The real-time executive for `dct-bench run` (rate from `rate_hz`; watchdog policies).
    #[serde(default)]
    pub rt: Option<dct_rt::RtConfig>,
    /// Acceptance criteria: each gives a verdict (and a JUnit test case).
    #[serde(default)]
    pub criteria: Vec<crate::criteria::CriterionSpec>,
    /// Faults to inject (`[faults]`); read with [`crate::faults::ScenarioFaults::load`].
    #[serde(default)]
    pub faults: Option<crate::faults::ScenarioFaults>,
}

/// The plant a scenario runs. Deserialize reads back what Serialize wrote (a run's
/// `config.json`; one written before `clock` existed reads as the wall clock): a plant is
/// made from scenario files by [`Scenario::load`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum PlantSpec {
    DriveLine {
        params: Box<DriveLineParams>,
        initial: InitialState,
        tcu: Box<TcuConfig>,
        tcu_kind: TcuKind,
        interface: Option<String>,
        /// `[tcu] clock`.
        #[serde(default)]
        clock: TcuClock,
    },
    Rig {
        params: Box<RigParams>,
    },
}

/// A scenario with every file it names loaded and validated.
#[derive(Debug, Clone, Serialize)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub source: PathBuf,
    pub duration_s: f64,
    pub rate_hz: f64,
    pub plant: PlantSpec,
    pub driver: DriverProfile,
    pub rattle: RattleThresholds,
    /// How shift quality and shaft-speed oscillation are measured.
    pub quality: crate::quality::QualitySettings,
    /// `[rt]`: the executive's settings for real-time runs; `None`: the bench's defaults.
    pub rt: Option<dct_rt::RtConfig>,
    pub criteria: Vec<crate::criteria::CriterionSpec>,
}

impl Scenario {
    pub fn tick_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    pub fn ticks(&self) -> u64 {
        (self.duration_s * self.rate_hz).round() as u64
    }

    /// Loads a scenario file and everything it names.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        Scenario::load_from(&FileSources, path)
    }

    /// Loads a scenario and the files it names, their texts from `sources` (a campaign case:
    /// the files with the case's overrides applied).
    pub fn load_from(sources: &dyn Sources, path: &Path) -> Result<Scenario, ConfigError> {
        let file: ScenarioFile = load_toml_from(sources, path)?;
        Scenario::resolve(file, path, sources)
    }

    /// Parses a scenario from text (embedded defaults); relative paths resolve against `base`.
    pub fn from_text(text: &str, source: &Path) -> Result<Scenario, ConfigError> {
        let file: ScenarioFile = parse_toml(text, source)?;
        Scenario::resolve(file, source, &FileSources)
    }

    fn resolve(
        f: ScenarioFile,
        path: &Path,
        sources: &dyn Sources,
    ) -> Result<Scenario, ConfigError> {
        f.validate_settings(path)?;
        let quality = f.quality_settings(path)?;
        let plant = f.resolve_plant(path, sources)?;
        Ok(Scenario {
            name: f.name,
            description: f.description,
            source: path.to_path_buf(),
            duration_s: f.duration_s,
            rate_hz: f.rate_hz,
            plant,
            driver: f.driver,
            rattle: f.rattle,
            quality,
            rt: f.rt,
            criteria: f.criteria,
        })
    }
}

/// `ConfigError::invalid` for a key of the scenario file itself.
fn invalid(path: &Path, key: &str, message: String) -> ConfigError {
    ConfigError::invalid(path, key, message)
}

impl ScenarioFile {
    /// `[quality]` over the shipped defaults, checked against the tick rate.
    fn quality_settings(
        &self,
        path: &Path,
    ) -> Result<crate::quality::QualitySettings, ConfigError> {
        let q = crate::quality::QualitySettings::with_overrides(self.quality.as_ref())
            .map_err(|m| invalid(path, "quality", m))?;
        q.validate(self.rate_hz)
            .map_err(|(k, m)| invalid(path, &k, m))?;
        Ok(q)
    }

    /// Checks the keys of the scenario file itself (not the files it names), in file order.
    fn validate_settings(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |key: &str, msg: String| invalid(path, key, msg);
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(bad(
                "duration_s",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.duration_s
                ),
            ));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz >= 100.0 && self.rate_hz <= 100_000.0) {
            return Err(bad(
                "rate_hz",
                format!("must be within 100..100000 Hz, got {}", self.rate_hz),
            ));
        }
        self.driver.validate().map_err(|(k, m)| bad(&k, m))?;
        for (i, c) in self.criteria.iter().enumerate() {
            c.validate(&format!("criteria[{i}]"))
                .map_err(|(k, m)| bad(&k, m))?;
        }
        if let Some(faults) = &self.faults {
            faults.validate().map_err(|(k, m)| bad(&k, m))?;
        }
        if let Some(rt) = &self.rt {
            rt.validate().map_err(|e| bad("rt", e.to_string()))?;
        }
        let t = &self.rattle;
        if !(t.rattle_impacts_per_s > 0.0
            && (0.0..=1.0).contains(&t.loaded_contact_fraction)
            && t.rattle_min_impact_speed_m_s >= 0.0)
        {
            return Err(bad(
                "rattle",
                "thresholds: impacts/s > 0, loaded fraction within 0..1, impact speed >= 0, window > 0, persistence within 0..1".into(),
            ));
        }
        Ok(())
    }

    /// Loads and validates the plant file the scenario names (`plant` or `rig`, exactly one).
    fn resolve_plant(&self, path: &Path, sources: &dyn Sources) -> Result<PlantSpec, ConfigError> {
        let dir = path.parent().unwrap_or(Path::new("."));
        match (&self.plant, &self.rig) {
            (Some(_), Some(_)) => Err(invalid(
                path,
                "rig",
                "a scenario names either `plant` or `rig`, not both".into(),
            )),
            (None, None) => Err(invalid(
                path,
                "plant",
                "missing: name the driveline file (`plant = ...`) or the rig file (`rig = ...`)"
                    .into(),
            )),
            (None, Some(rig)) => {
                let params = load_plant_file(sources, &dir.join(rig), RigParams::validate)?;
                Ok(PlantSpec::Rig {
                    params: Box::new(params),
                })
            }
            (Some(plant), None) => self.resolve_driveline(path, sources, &dir.join(plant)),
        }
    }

    /// A driveline scenario: the driveline file, `[initial]`, the TCU calibration and `[tcu]`.
    fn resolve_driveline(
        &self,
        path: &Path,
        sources: &dyn Sources,
        plant_file: &Path,
    ) -> Result<PlantSpec, ConfigError> {
        let bad = |key: &str, msg: String| invalid(path, key, msg);
        let params = load_plant_file(sources, plant_file, DriveLineParams::validate)?;
        let initial = self.initial.clone().ok_or_else(|| {
            bad(
                "initial",
                "missing: a driveline scenario needs [initial]".into(),
            )
        })?;
        initial
            .validate("initial")
            .map_err(|e| bad(&e.key, e.message))?;
        let (tcu, section) = self.resolve_tcu(path, sources)?;
        Ok(PlantSpec::DriveLine {
            params: Box::new(params),
            initial,
            tcu: Box::new(tcu),
            tcu_kind: section.kind,
            interface: section.interface,
            clock: section.clock,
        })
    }

    /// The TCU calibration file with `[tcu] strategy` applied, validated, and the `[tcu]` section.
    fn resolve_tcu(
        &self,
        path: &Path,
        sources: &dyn Sources,
    ) -> Result<(TcuConfig, TcuSection), ConfigError> {
        let bad = |key: &str, msg: String| invalid(path, key, msg);
        let dir = path.parent().unwrap_or(Path::new("."));
        let tcu_file = self.tcu_config.as_ref().ok_or_else(|| {
            bad(
                "tcu_config",
                "missing: name the TCU calibration file".into(),
            )
        })?;
        let tcu_path = dir.join(tcu_file);
        let mut tcu: TcuConfig = load_toml_from(sources, &tcu_path)?;
        let section = self.tcu.clone().ok_or_else(|| {
            bad(
                "tcu",
                "missing: [tcu] kind = \"builtin\" or \"external\"".into(),
            )
        })?;
        if let Some(s) = section.strategy {
            tcu.strategy = s;
        }
        tcu.validate("tcu").map_err(|e| {
            ConfigError::invalid(
                &tcu_path,
                e.key.trim_start_matches("tcu.").to_string(),
                e.message,
            )
        })?;
        if section.kind == TcuKind::External && section.interface.is_none() {
            return Err(bad(
                "tcu.interface",
                "an external TCU needs the CAN interface it is on".into(),
            ));
        }
        Ok((tcu, section))
    }
}

/// Loads a plant parameter file and validates it; errors name that file.
fn load_plant_file<T: serde::de::DeserializeOwned>(
    sources: &dyn Sources,
    file: &Path,
    validate: impl Fn(&T) -> Result<(), ParamError>,
) -> Result<T, ConfigError> {
    let params: T = load_toml_from(sources, file)?;
    validate(&params).map_err(|e| ConfigError::invalid(file, e.key, e.message))?;
    Ok(params)
}
