//! `config.json` of a real-time run: the resolved scenario, the executive's settings and how
//! the run was made ([`RunSetup`]); everything replay needs to re-create the plant.

use crate::replay::ReplayError;
use dct_rt::RtConfig;
use dct_scenario::{DriverProfile, PlantSpec, Scenario, TcuClock};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the resolved config in a run directory.
pub const CONFIG_FILE: &str = "config.json";

/// How the run was made, besides the scenario.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSetup {
    /// Ticks the run was to compute.
    pub ticks: u64,
    /// `None`: the in-process virtual bus with the built-in TCU.
    pub iface: Option<String>,
    pub builtin_tcu: bool,
    /// Cycle of the built-in TCU, ms of simulated time.
    pub tcu_cycle_ms: f64,
    /// Every N-th tick went into series.csv.
    pub series_every: usize,
    pub bench_version: String,
    /// Whose time the run ran on (wall: the executive; virtual: the step protocol).
    #[serde(default)]
    pub clock: TcuClock,
}

/// `config.json` of a real-time run: everything replay needs to re-create the plant.
#[derive(Debug, Clone, Serialize)]
pub struct RunConfig<'a> {
    pub scenario: &'a Scenario,
    pub rt: &'a RtConfig,
    pub run: &'a RunSetup,
}

/// `config.json` read back.
#[derive(Debug, Clone)]
pub struct RecordedConfig {
    pub scenario: Scenario,
    pub rt: RtConfig,
    pub run: RunSetup,
}

/// The serialized form of [`Scenario`] (which is `Serialize` only), read back field for field.
#[derive(Deserialize)]
struct ScenarioRecord {
    name: String,
    description: String,
    source: PathBuf,
    duration_s: f64,
    rate_hz: f64,
    plant: PlantSpec,
    driver: DriverProfile,
    rattle: dct_model::rattle::RattleThresholds,
    #[serde(default)]
    quality: dct_scenario::QualitySettings,
    #[serde(default)]
    rt: Option<RtConfig>,
    #[serde(default)]
    criteria: Vec<dct_scenario::criteria::CriterionSpec>,
}

#[derive(Deserialize)]
struct ConfigRecord {
    scenario: ScenarioRecord,
    rt: RtConfig,
    run: RunSetup,
}

impl RecordedConfig {
    pub fn to_json(scenario: &Scenario, rt: &RtConfig, run: &RunSetup) -> Result<String, String> {
        serde_json::to_string_pretty(&RunConfig { scenario, rt, run })
            .map_err(|e| format!("cannot serialize the run config: {e}"))
    }

    /// Parses `config.json` text.
    pub fn from_json(text: &str) -> Result<RecordedConfig, String> {
        let c: ConfigRecord =
            serde_json::from_str(text).map_err(|e| format!("config.json: {e}"))?;
        let s = c.scenario;
        Ok(RecordedConfig {
            scenario: Scenario {
                name: s.name,
                description: s.description,
                source: s.source,
                duration_s: s.duration_s,
                rate_hz: s.rate_hz,
                plant: s.plant,
                driver: s.driver,
                rattle: s.rattle,
                quality: s.quality,
                rt: s.rt,
                criteria: s.criteria,
            },
            rt: c.rt,
            run: c.run,
        })
    }

    pub fn read(dir: &Path) -> Result<RecordedConfig, ReplayError> {
        let path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| ReplayError::Input {
            what: path.display().to_string(),
            why: e.to_string(),
        })?;
        RecordedConfig::from_json(&text).map_err(|why| ReplayError::Input {
            what: path.display().to_string(),
            why,
        })
    }
}
