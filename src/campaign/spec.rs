//! The campaign file (`bench-configs/campaigns/*.toml`) as written, and its checks.
//!
//! ```toml
//! name = "crossing_x_preselect"
//! scenarios = ["../scenarios/runup_a.toml"]   # base scenario(s), relative to this file
//! seed = 7                                    # random and Latin-hypercube samples
//! zip = false                                 # true: the i-th values of every axis together
//!
//! [set]                                       # the same override in every case
//! duration_s = 4.0
//!
//! [[axes]]
//! path = "tcu.crossing_time_s"
//! range = { from = 0.1, to = 0.5, steps = 5 }
//!
//! [[axes]]
//! path = "tcu.preselect_lead_s[0]"
//! values = [0.4, 0.8, 1.2]
//!
//! [report]
//! metrics = ["rattle_energy_j", "shift_time_s_max"]
//! ```

use dct_scenario::overrides::KeyPath;
use dct_scenario::{load_toml, ConfigError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Values from `from` to `to` in `steps` equal steps (`log`: equal ratios).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeSpec {
    pub from: f64,
    pub to: f64,
    pub steps: usize,
    #[serde(default)]
    pub log: bool,
}

/// `count` seeded samples within `min..max` (`log`: uniform in the logarithm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleSpec {
    pub min: f64,
    pub max: f64,
    pub count: usize,
    #[serde(default)]
    pub log: bool,
}

/// One axis: a path and exactly one way of giving its values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisSpec {
    pub path: String,
    /// Text for plots and tables (default: the path).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub values: Option<Vec<toml::Value>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<RangeSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random: Option<SampleSpec>,
    /// All Latin-hypercube axes form one joint design (their samples go together).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latin_hypercube: Option<SampleSpec>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportSpec {
    /// Headline metrics (results.csv column names) for the tables and plots.
    #[serde(default)]
    pub metrics: Vec<String>,
}

/// The campaign file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub scenarios: Vec<PathBuf>,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub zip: bool,
    /// Overrides applied to every case (nested tables are dotted paths).
    #[serde(default)]
    pub set: toml::Table,
    #[serde(default)]
    pub axes: Vec<AxisSpec>,
    #[serde(default)]
    pub report: ReportSpec,
}

/// The default headline metrics.
pub const DEFAULT_METRICS: [&str; 3] =
    ["rattle_energy_j", "rattle_index_w_max", "shift_time_s_max"];

/// `[set]` flattened to (path, value): nested tables join their keys with dots; a quoted key
/// may itself hold a dotted path with indices (`"tcu.preselect_lead_s[0]" = 0.5`).
pub fn flatten_set(table: &toml::Table) -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => walk(&path, inner, out),
                other => out.push((path, other.clone())),
            }
        }
    }
    let mut out = Vec::new();
    walk("", table, &mut out);
    out
}

impl AxisSpec {
    /// How many ways of giving values it has (must be exactly one).
    fn sources(&self) -> usize {
        [
            self.values.is_some(),
            self.range.is_some(),
            self.random.is_some(),
            self.latin_hypercube.is_some(),
        ]
        .iter()
        .filter(|x| **x)
        .count()
    }

    pub fn label(&self) -> &str {
        self.label.as_deref().unwrap_or(&self.path)
    }
}

fn check_samples(at: &str, s: &SampleSpec) -> Result<(), String> {
    if !(s.min.is_finite() && s.max.is_finite() && s.min <= s.max) {
        return Err(format!("{at}: min and max must be finite with min <= max"));
    }
    if s.count == 0 {
        return Err(format!("{at}.count: at least 1"));
    }
    if s.log && s.min <= 0.0 {
        return Err(format!("{at}: log sampling needs min > 0"));
    }
    Ok(())
}

impl CampaignFile {
    /// Reads and checks a campaign file; errors name the file, the key and the line.
    pub fn load(path: &Path) -> Result<CampaignFile, ConfigError> {
        let c: CampaignFile = load_toml(path)?;
        c.validate()
            .map_err(|(k, m)| ConfigError::invalid(path, k, m))?;
        Ok(c)
    }

    fn validate(&self) -> Result<(), (String, String)> {
        if self.scenarios.is_empty() {
            return Err(("scenarios".into(), "name at least one base scenario".into()));
        }
        let mut seen = BTreeMap::new();
        for (path, _) in flatten_set(&self.set) {
            KeyPath::parse(&path).map_err(|m| (format!("set.{path}"), m))?;
        }
        for (i, a) in self.axes.iter().enumerate() {
            let at = format!("axes[{i}]");
            KeyPath::parse(&a.path).map_err(|m| (format!("{at}.path"), m))?;
            if let Some(j) = seen.insert(a.path.clone(), i) {
                return Err((
                    format!("{at}.path"),
                    format!("`{}` is already axes[{j}]", a.path),
                ));
            }
            if a.sources() != 1 {
                return Err((
                    at,
                    "give exactly one of `values`, `range`, `random`, `latin_hypercube`".into(),
                ));
            }
            if let Some(v) = &a.values {
                if v.is_empty() {
                    return Err((format!("{at}.values"), "at least one value".into()));
                }
            }
            if let Some(r) = &a.range {
                if !(r.from.is_finite() && r.to.is_finite()) || r.steps == 0 {
                    return Err((
                        format!("{at}.range"),
                        "from and to finite, steps at least 1".into(),
                    ));
                }
                if r.log && (r.from <= 0.0 || r.to <= 0.0) {
                    return Err((format!("{at}.range"), "log steps need from, to > 0".into()));
                }
            }
            if let Some(s) = &a.random {
                check_samples(&format!("{at}.random"), s).map_err(|m| (at.clone(), m))?;
            }
            if let Some(s) = &a.latin_hypercube {
                check_samples(&format!("{at}.latin_hypercube"), s).map_err(|m| (at.clone(), m))?;
            }
        }
        let lhs: Vec<usize> = self
            .axes
            .iter()
            .filter_map(|a| a.latin_hypercube.as_ref().map(|s| s.count))
            .collect();
        if lhs.windows(2).any(|w| w[0] != w[1]) {
            return Err((
                "axes".into(),
                format!("the Latin-hypercube axes form one design: they need the same count, got {lhs:?}"),
            ));
        }
        for m in &self.report.metrics {
            if super::metrics::metric(m).is_none() {
                return Err((
                    "report.metrics".into(),
                    format!(
                        "unknown metric `{m}`; known: {}",
                        super::metrics::METRICS
                            .iter()
                            .map(|m| m.name)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The headline metrics: `[report] metrics`, or the defaults.
    pub fn headline_metrics(&self) -> Vec<String> {
        if self.report.metrics.is_empty() {
            DEFAULT_METRICS.iter().map(|s| s.to_string()).collect()
        } else {
            self.report.metrics.clone()
        }
    }
}
