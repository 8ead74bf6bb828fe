//! Every case resolved and validated before the first one runs: its overrides applied to the
//! TOML documents (scenario, plant, TCU calibration or rig), the documents loaded through
//! the normal scenario loader (every check of a plain load applies), and each override
//! confirmed to be in force in the loaded scenario (an override that something else
//! overrides again would vary nothing and is refused).

use super::axes::{expand, CasePoint};
use super::spec::{flatten_set, CampaignFile};
use dct_scenario::overrides::{KeyPath, OverriddenSources, Segment};
use dct_scenario::{FileSources, Scenario};
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Which document an axis path addresses.
#[derive(Debug, Clone, PartialEq)]
enum Target {
    Scenario(KeyPath),
    Plant(KeyPath),
    Rig(KeyPath),
    Calibration(KeyPath),
}

/// Keys of the scenario's own `[tcu]` table; every other `tcu.*` is the calibration file.
const SCENARIO_TCU_KEYS: [&str; 3] = ["strategy", "kind", "interface"];

fn target(path: &KeyPath) -> Result<Target, String> {
    let tail = path.tail();
    let first_of_tail = tail.root().unwrap_or("");
    match (path.root(), tail.0.is_empty()) {
        (Some("plant"), false) => Ok(Target::Plant(tail)),
        (Some("rig"), false) => Ok(Target::Rig(tail)),
        (Some("tcu"), true) => {
            Err("`tcu` alone is not a value: name a key (`tcu.crossing_time_s`)".into())
        }
        (Some("tcu"), false) if SCENARIO_TCU_KEYS.contains(&first_of_tail) => {
            Ok(Target::Scenario(path.clone()))
        }
        (Some("tcu"), false) => Ok(Target::Calibration(tail)),
        (Some("faults"), _) => Err(
            "[faults] are not injected in lockstep (no bus): a campaign cannot vary them".into(),
        ),
        (Some("rt"), _) => {
            Err("[rt] configures the real-time executive: it has no effect in lockstep".into())
        }
        _ => Ok(Target::Scenario(path.clone())),
    }
}

/// Where the loaded scenario holds what `target` set (JSON of [`Scenario`]); `None`: a file
/// name (its effect is the file).
fn resolved_location(t: &Target) -> Option<Vec<Segment>> {
    let key = |k: &str| Segment::Key(k.to_string());
    let under = |prefix: &[&str], tail: &KeyPath| {
        let mut v: Vec<Segment> = prefix.iter().map(|k| key(k)).collect();
        v.extend(tail.0.iter().cloned());
        Some(v)
    };
    match t {
        Target::Plant(tail) => under(&["plant", "DriveLine", "params"], tail),
        Target::Rig(tail) => under(&["plant", "Rig", "params"], tail),
        Target::Calibration(tail) => under(&["plant", "DriveLine", "tcu"], tail),
        Target::Scenario(p) => match p.root() {
            Some("plant" | "rig" | "tcu_config") => None,
            Some("tcu") => match p.tail().root() {
                Some("strategy") => under(&["plant", "DriveLine", "tcu"], &p.tail()),
                Some("kind") => under(&["plant", "DriveLine", "tcu_kind"], &p.tail().tail()),
                _ => under(&["plant", "DriveLine", "interface"], &p.tail().tail()),
            },
            Some("initial") => under(&["plant", "DriveLine", "initial"], &p.tail()),
            _ => Some(p.0.clone()),
        },
    }
}

fn lookup<'a>(v: &'a serde_json::Value, path: &[Segment]) -> Option<&'a serde_json::Value> {
    path.iter().try_fold(v, |v, s| match s {
        Segment::Key(k) => v.get(k),
        Segment::Index(i) => v.get(i),
    })
}

/// The value in force equals the override: numbers compare as numbers, and one number
/// equals a list of that number (a calibration's "one value for every shift").
fn same(set: &serde_json::Value, got: &serde_json::Value) -> bool {
    match (set, got) {
        (a, b) if a.is_number() && b.is_number() => a.as_f64() == b.as_f64(),
        (a, serde_json::Value::Array(items)) if a.is_number() => {
            !items.is_empty() && items.iter().all(|x| same(a, x))
        }
        (serde_json::Value::Array(a), serde_json::Value::Array(b)) => {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same(x, y))
        }
        (a, b) => a == b,
    }
}

/// One case, ready to run.
#[derive(Debug, Clone)]
pub struct ResolvedCase {
    pub index: usize,
    pub id: String,
    /// The base scenario as the campaign names it.
    pub base: PathBuf,
    /// (axis path, value), in axis order.
    pub values: Vec<(String, toml::Value)>,
    pub scenario: Scenario,
    /// SHA-256 of the resolved scenario (every parameter of plant, TCU and driver).
    pub config_sha256: String,
    /// The scenario has [faults], which lockstep cannot inject: its criteria are skipped.
    pub faults_not_injected: bool,
}

impl ResolvedCase {
    /// "0007 (tcu.crossing_time_s = 0.2, tcu.preselect_lead_s[0] = 0.8)".
    pub fn describe(&self) -> String {
        let v: Vec<String> = self
            .values
            .iter()
            .map(|(p, v)| format!("{p} = {v}"))
            .collect();
        format!(
            "{} ({}{})",
            self.id,
            self.base.display(),
            if v.is_empty() {
                String::new()
            } else {
                format!(": {}", v.join(", "))
            }
        )
    }

    pub fn ticks(&self) -> u64 {
        self.scenario.ticks()
    }
}

/// A campaign with every case resolved, and the hash that identifies it.
pub struct ResolvedCampaign {
    pub file: CampaignFile,
    pub source: PathBuf,
    pub axis_values: Vec<Vec<toml::Value>>,
    pub cases: Vec<ResolvedCase>,
    pub record: CampaignRecord,
}

/// `campaign.json`: the resolved campaign. Everything in it but `source` and `hash` goes
/// into the hash, so shards that differ in any parameter file do not merge.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct CampaignRecord {
    pub name: String,
    pub description: String,
    pub bench_version: String,
    pub seed: u64,
    pub zip: bool,
    pub scenarios: Vec<PathBuf>,
    pub set: Vec<(String, serde_json::Value)>,
    pub axes: Vec<AxisRecord>,
    pub metrics: Vec<String>,
    pub cases: Vec<CaseRecord>,
    /// SHA-256 (hex) of this record without `source` and `hash`.
    #[serde(default)]
    pub hash: String,
    /// The campaign file as given on the command line.
    #[serde(default)]
    pub source: PathBuf,
}

#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct AxisRecord {
    pub path: String,
    pub label: String,
    pub values: Vec<serde_json::Value>,
}

#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct CaseRecord {
    pub id: String,
    pub scenario: PathBuf,
    pub values: Vec<(String, serde_json::Value)>,
    pub config_sha256: String,
}

fn to_json(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl CampaignRecord {
    pub fn compute_hash(&self) -> String {
        let mut r = self.clone();
        r.hash.clear();
        r.source = PathBuf::new();
        sha256_hex(&serde_json::to_vec(&r).unwrap_or_default())
    }
}

/// The file a scenario key (`plant`, `rig`, `tcu_config`) names, as the loader joins it.
fn named_file(sources: &OverriddenSources, scenario: &Path, key: &str) -> Result<PathBuf, String> {
    let text = dct_scenario::Sources::read(sources, scenario).map_err(|e| e.to_string())?;
    let doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| format!("{}: {}", scenario.display(), e.message()))?;
    let name = doc
        .get(key)
        .and_then(|v| v.as_str())
        .ok_or_else(|| format!("{}: the scenario names no `{key}` file", scenario.display()))?;
    Ok(scenario.parent().unwrap_or(Path::new(".")).join(name))
}

/// Applies the overrides (scenario document first: it may name other files) and loads.
fn load_case(
    scenario_path: &Path,
    overrides: &[(String, toml::Value)],
) -> Result<Scenario, (String, String)> {
    let mut sources = OverriddenSources::new(&FileSources);
    let mut targets = Vec::new();
    for (path, value) in overrides {
        let kp = KeyPath::parse(path).map_err(|m| (path.clone(), m))?;
        targets.push((path, target(&kp).map_err(|m| (path.clone(), m))?, value));
    }
    let scenario_first = |t: &Target| !matches!(t, Target::Scenario(_));
    targets.sort_by_key(|(_, t, _)| scenario_first(t));
    for (path, t, value) in &targets {
        let (file, kp) = match t {
            Target::Scenario(kp) => (scenario_path.to_path_buf(), kp),
            Target::Plant(kp) => (
                named_file(&sources, scenario_path, "plant").map_err(|m| ((*path).clone(), m))?,
                kp,
            ),
            Target::Rig(kp) => (
                named_file(&sources, scenario_path, "rig").map_err(|m| ((*path).clone(), m))?,
                kp,
            ),
            Target::Calibration(kp) => (
                named_file(&sources, scenario_path, "tcu_config")
                    .map_err(|m| ((*path).clone(), m))?,
                kp,
            ),
        };
        sources
            .set_toml(&file, kp, value)
            .map_err(|e| ((*path).clone(), e.to_string()))?;
    }
    let scenario = Scenario::load_from(&sources, scenario_path)
        .map_err(|e| (blame(&targets, &e), e.to_string()))?;
    let json = serde_json::to_value(&scenario).map_err(|e| (String::new(), e.to_string()))?;
    for (path, t, value) in &targets {
        let Some(loc) = resolved_location(t) else {
            continue;
        };
        let set = to_json(value);
        match lookup(&json, &loc) {
            Some(got) if same(&set, got) => {}
            Some(got) => {
                return Err(((*path).clone(), format!(
                    "set to {set} but {got} is in force in the loaded scenario (something else overrides it, e.g. the scenario's [tcu] strategy over the calibration's)"
                )))
            }
            None => {
                return Err(((*path).clone(), "the loaded scenario has no such value: it would vary nothing".into()))
            }
        }
    }
    Ok(scenario)
}

/// The override a loader error is about: the one whose key (in its own document) the error's
/// key starts with, or that starts with the error's key; "(none: the base files)" if none.
fn blame(targets: &[(&String, Target, &toml::Value)], e: &dct_scenario::ConfigError) -> String {
    let dct_scenario::ConfigError::Invalid { key, .. } = e else {
        return "(none: the base files)".into();
    };
    // The TCU calibration's checks name their keys with a `tcu.` prefix.
    let keys = [key.as_str(), key.trim_start_matches("tcu.")];
    targets
        .iter()
        .find(|(_, t, _)| {
            let (Target::Scenario(kp)
            | Target::Plant(kp)
            | Target::Rig(kp)
            | Target::Calibration(kp)) = t;
            let own = kp.to_string();
            keys.iter()
                .any(|k| !k.is_empty() && (own.starts_with(k) || k.starts_with(&own)))
        })
        .map(|(p, _, _)| (*p).clone())
        .unwrap_or_else(|| "(none: the base files)".into())
}

fn case_id(index: usize, total: usize) -> String {
    let width = total.saturating_sub(1).to_string().len().max(4);
    format!("{index:0width$}")
}

/// Resolves every case; on any invalid case nothing is returned but the errors, each naming
/// the campaign file, the case, the axis and the file and key at fault.
pub fn resolve(source: &Path, file: CampaignFile) -> Result<ResolvedCampaign, Vec<String>> {
    let at = |m: String| vec![format!("{}: {m}", source.display())];
    let points: Vec<CasePoint> = expand(&file).map_err(at)?;
    let axis_values: Vec<Vec<toml::Value>> = file
        .axes
        .iter()
        .enumerate()
        .map(|(i, a)| super::axes::axis_values(a, i, file.seed))
        .collect();
    let dir = source.parent().unwrap_or(Path::new("."));
    let set = flatten_set(&file.set);
    let mut cases = Vec::with_capacity(points.len());
    let mut errors = Vec::new();
    for (index, p) in points.iter().enumerate() {
        let id = case_id(index, points.len());
        let base = file.scenarios[p.scenario].clone();
        let values: Vec<(String, toml::Value)> = file
            .axes
            .iter()
            .map(|a| a.path.clone())
            .zip(p.values.iter().cloned())
            .collect();
        let overrides: Vec<(String, toml::Value)> =
            set.iter().cloned().chain(values.iter().cloned()).collect();
        let faults = dct_scenario::ScenarioFaults::load(&dir.join(&base)).map(|f| !f.is_empty());
        match load_case(&dir.join(&base), &overrides).and_then(|s| {
            faults
                .map(|f| (s, f))
                .map_err(|e| ("(none: the base files)".to_string(), e.to_string()))
        }) {
            Ok((mut scenario, faults_not_injected)) => {
                scenario.source = base.clone();
                let config_sha256 = sha256_hex(&serde_json::to_vec(&scenario).unwrap_or_default());
                cases.push(ResolvedCase {
                    index,
                    id,
                    base,
                    values,
                    scenario,
                    config_sha256,
                    faults_not_injected,
                });
            }
            Err((axis, message)) => {
                let shown: Vec<String> = values.iter().map(|(p, v)| format!("{p} = {v}")).collect();
                errors.push(format!(
                    "{}: case {id} ({}{}): axis `{axis}`: {message}",
                    source.display(),
                    base.display(),
                    if shown.is_empty() {
                        String::new()
                    } else {
                        format!(": {}", shown.join(", "))
                    }
                ));
            }
        }
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    let record = record_of(source, &file, &axis_values, &set, &cases);
    Ok(ResolvedCampaign {
        file,
        source: source.to_path_buf(),
        axis_values,
        cases,
        record,
    })
}

fn record_of(
    source: &Path,
    file: &CampaignFile,
    axis_values: &[Vec<toml::Value>],
    set: &[(String, toml::Value)],
    cases: &[ResolvedCase],
) -> CampaignRecord {
    let mut r = CampaignRecord {
        name: file.name.clone(),
        description: file.description.clone(),
        bench_version: env!("CARGO_PKG_VERSION").to_string(),
        seed: file.seed,
        zip: file.zip,
        scenarios: file.scenarios.clone(),
        set: set.iter().map(|(p, v)| (p.clone(), to_json(v))).collect(),
        axes: file
            .axes
            .iter()
            .zip(axis_values)
            .map(|(a, v)| AxisRecord {
                path: a.path.clone(),
                label: a.label().to_string(),
                values: v.iter().map(to_json).collect(),
            })
            .collect(),
        metrics: file.headline_metrics(),
        cases: cases
            .iter()
            .map(|c| CaseRecord {
                id: c.id.clone(),
                scenario: c.base.clone(),
                values: c
                    .values
                    .iter()
                    .map(|(p, v)| (p.clone(), to_json(v)))
                    .collect(),
                config_sha256: c.config_sha256.clone(),
            })
            .collect(),
        hash: String::new(),
        source: source.to_path_buf(),
    };
    r.hash = r.compute_hash();
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kp(s: &str) -> KeyPath {
        KeyPath::parse(s).unwrap()
    }

    #[test]
    fn paths_address_the_right_document() {
        assert_eq!(
            target(&kp("plant.oil.temperature_c")),
            Ok(Target::Plant(kp("oil.temperature_c")))
        );
        assert_eq!(
            target(&kp("tcu.preselect_lead_s[0]")),
            Ok(Target::Calibration(kp("preselect_lead_s[0]")))
        );
        assert_eq!(
            target(&kp("tcu.strategy")),
            Ok(Target::Scenario(kp("tcu.strategy")))
        );
        assert_eq!(
            target(&kp("initial.engine_speed_rpm")),
            Ok(Target::Scenario(kp("initial.engine_speed_rpm")))
        );
        assert_eq!(target(&kp("plant")), Ok(Target::Scenario(kp("plant"))));
        assert!(target(&kp("faults.tcu_silent_from_s"))
            .unwrap_err()
            .contains("lockstep"));
        assert!(target(&kp("rt.mlockall")).is_err());
    }

    #[test]
    fn values_in_force_compare_as_numbers_and_lists() {
        use serde_json::json;
        assert!(same(&json!(1), &json!(1.0)));
        assert!(same(&json!(0.5), &json!([0.5, 0.5, 0.5, 0.5, 0.5])));
        assert!(!same(&json!(0.5), &json!([0.5, 0.3])));
        assert!(same(&json!("b"), &json!("b")) && !same(&json!("a"), &json!("b")));
    }

    #[test]
    fn ids_are_zero_padded() {
        assert_eq!(case_id(7, 12), "0007");
        assert_eq!(case_id(7, 20000), "00007");
    }
}
