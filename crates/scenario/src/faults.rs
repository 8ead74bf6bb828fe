//! `[faults]` of a scenario: frame faults the bench injects on its own frames (the TCU must
//! notice them), and faults of the built-in TCU for tests (it falls silent).
//!
//! ```toml
//! [faults]
//! tcu_silent_from_s = 1.5          # the built-in TCU drops every frame from 1.5 s on
//!
//! [[faults.bench]]                 # one dct_can::FaultSpec, as in docs/bus.md
//! message = "BENCH_TransSpeeds"
//! start_s = 1.0
//! end_s = 1.2
//! fault = "crc_corrupt"
//! ```
//!
//! Kept apart from [`crate::Scenario`] (whose fields the run's recorded config mirrors):
//! [`ScenarioFaults::load`] reads them from the scenario file, and `Scenario::load` checks
//! them, so a scenario with bad faults does not load.

use crate::load::{load_toml, ConfigError};
use dct_can::{FaultConfig, FaultSpec};
use dct_signals::{Codec, NODE_BENCH};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `[faults]` table as written.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFaults {
    /// Faults on the bench's own frames, simulated time (`dct_can::FaultSpec`, unchanged).
    #[serde(default)]
    pub bench: Vec<FaultSpec>,
    /// The built-in TCU drops every frame it sends from this TCU time on, s. Only for the
    /// built-in TCU (an external one is silenced on its own side, e.g. `dct-tcu
    /// --silent-from-s`).
    #[serde(default)]
    pub tcu_silent_from_s: Option<f64>,
}

impl ScenarioFaults {
    /// No faults at all.
    pub fn is_empty(&self) -> bool {
        self.bench.is_empty() && self.tcu_silent_from_s.is_none()
    }

    /// The bench's frame faults in the form `dct_can::Transmitter` takes.
    pub fn bench_config(&self) -> FaultConfig {
        FaultConfig {
            faults: self.bench.clone(),
        }
    }

    /// The `[faults]` of the scenario file at `path` (none: empty), validated; errors name
    /// the file, the key and the line, as `Scenario::load`'s do.
    pub fn load(path: &Path) -> Result<ScenarioFaults, ConfigError> {
        let file: crate::scenario::ScenarioFile = load_toml(path)?;
        let faults = file.faults.unwrap_or_default();
        faults
            .validate()
            .map_err(|(k, m)| ConfigError::invalid(path, k, m))?;
        Ok(faults)
    }

    /// Windows, times and messages against the embedded DBC: each bench fault must be on a
    /// message the bench sends. Errors: (key, message).
    pub fn validate(&self) -> Result<(), (String, String)> {
        if let Some(t) = self.tcu_silent_from_s {
            if !(t.is_finite() && t >= 0.0) {
                return Err((
                    "faults.tcu_silent_from_s".into(),
                    format!("must be a time >= 0 s, got {t}"),
                ));
            }
        }
        if self.bench.is_empty() {
            return Ok(());
        }
        let codec = Codec::embedded().map_err(|e| ("faults".into(), format!("the DBC: {e}")))?;
        dct_can::fault::FaultInjector::new(&codec, NODE_BENCH, &self.bench_config()).map_err(
            |e| {
                (
                    format!("faults.bench[{}]", e.index),
                    format!("{} ({})", e.what, e.message),
                )
            },
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn scenario_with(faults: &str) -> tempfile::TempDir {
        let dir = tempfile::tempdir().expect("temp dir");
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench-configs");
        for f in ["dct_paper.toml", "tcu_reference.toml"] {
            std::fs::copy(src.join(f), dir.path().join(f)).expect("copy config");
        }
        let base = std::fs::read_to_string(src.join("scenarios/runup_a.toml")).expect("read");
        let base = base.replace("../", "");
        let mut f = std::fs::File::create(dir.path().join("s.toml")).expect("create");
        write!(f, "{base}\n{faults}").expect("write");
        dir
    }

    #[test]
    fn faults_load_and_reach_the_transmitter_config() {
        let d = scenario_with(
            "[faults]\ntcu_silent_from_s = 1.5\n[[faults.bench]]\nmessage = \"BENCH_TransSpeeds\"\nstart_s = 1.0\nend_s = 1.2\nfault = \"crc_corrupt\"\n",
        );
        let p = d.path().join("s.toml");
        crate::Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
        let f = ScenarioFaults::load(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f.tcu_silent_from_s, Some(1.5));
        assert_eq!(f.bench_config().faults.len(), 1);
        assert!(!f.is_empty());
    }

    #[test]
    fn no_faults_table_is_empty() {
        let d = scenario_with("");
        let f = ScenarioFaults::load(&d.path().join("s.toml")).unwrap_or_else(|e| panic!("{e}"));
        assert!(f.is_empty());
    }

    #[test]
    fn bad_faults_name_the_key() {
        for (text, key) in [
            (
                "[faults]\n[[faults.bench]]\nmessage = \"TCU_ClutchCmd\"\nstart_s = 1.0\nend_s = 1.2\nfault = \"drop\"\n",
                "faults.bench[0]",
            ),
            ("[faults]\ntcu_silent_from_s = -1.0\n", "faults.tcu_silent_from_s"),
            ("[faults]\ntcu_silent = 1.0\n", "faults"),
        ] {
            let d = scenario_with(text);
            let e = crate::Scenario::load(&d.path().join("s.toml"))
                .expect_err("bad faults are refused")
                .to_string();
            assert!(e.contains(key) && e.contains("s.toml"), "{key}: {e}");
        }
    }
}
