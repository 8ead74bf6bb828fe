//! A campaign's output directory: `campaign.json`, one file per finished case under
//! `cases/` (written to a temporary name, synced, then renamed: a case file is complete or
//! absent, also after a SIGKILL or a power cut), and reading them back for `--resume` and
//! `merge`.

use super::resolve::CampaignRecord;
use crate::summary::RunSummary;
use anyhow::{bail, Context};
use dct_scenario::Verdict;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// How a case ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CaseStatus {
    /// Ran; every criterion passed (or was skipped).
    Pass,
    /// Ran; a criterion failed (the metrics are valid).
    Fail,
    /// Did not give results: a panic, a diverged (non-finite) plant, a run error.
    Error,
}

impl CaseStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            CaseStatus::Pass => "pass",
            CaseStatus::Fail => "fail",
            CaseStatus::Error => "error",
        }
    }
}

/// `cases/<id>.json`: one case's outcome.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    pub campaign_hash: String,
    pub id: String,
    pub index: usize,
    /// The base scenario as the campaign names it.
    pub scenario: PathBuf,
    /// (axis path, value) in axis order.
    pub values: Vec<(String, serde_json::Value)>,
    pub status: CaseStatus,
    /// Why it failed or gave no results (empty when it passed).
    pub reason: String,
    pub summary: Option<RunSummary>,
    pub verdicts: Vec<Verdict>,
    /// Wall time of the case (s): the only figure that differs between identical runs.
    pub wall_s: f64,
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, synced to
/// disk, then renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

pub fn cases_dir(out: &Path) -> PathBuf {
    out.join("cases")
}

/// Starts a campaign directory: its `cases/` folder and `campaign.json` (the resolved
/// campaign, which later runs and merges check their own against).
pub fn start_campaign_dir(out: &Path, record: &CampaignRecord) -> anyhow::Result<()> {
    std::fs::create_dir_all(cases_dir(out))
        .with_context(|| format!("cannot create {}", out.display()))?;
    write_atomic(
        &out.join("campaign.json"),
        &serde_json::to_vec_pretty(record)?,
    )?;
    Ok(())
}

/// Records one finished case.
pub fn write_case(out: &Path, r: &CaseResult) -> anyhow::Result<()> {
    let path = cases_dir(out).join(format!("{}.json", r.id));
    let bytes = serde_json::to_vec_pretty(r)?;
    write_atomic(&path, &bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// The campaign a directory holds, if any.
pub fn read_record(dir: &Path) -> anyhow::Result<Option<CampaignRecord>> {
    let path = dir.join("campaign.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let r: CampaignRecord = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a campaign.json", path.display()))?;
    if r.hash != r.compute_hash() {
        bail!(
            "{}: its hash does not match its content (edited by hand?)",
            path.display()
        );
    }
    Ok(Some(r))
}

/// The finished cases in `dir`, by id. Leftover temporary files (a run killed while writing)
/// are ignored; a case file of another campaign is an error.
pub fn read_cases(dir: &Path, hash: &str) -> anyhow::Result<BTreeMap<String, CaseResult>> {
    let mut out = BTreeMap::new();
    let cases = cases_dir(dir);
    if !cases.exists() {
        return Ok(out);
    }
    for entry in
        std::fs::read_dir(&cases).with_context(|| format!("cannot list {}", cases.display()))?
    {
        let path = entry?.path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if name.starts_with('.') || !name.ends_with(".json") {
            continue;
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let r: CaseResult = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a case result", path.display()))?;
        if r.campaign_hash != hash {
            bail!(
                "{}: belongs to campaign {}, not {hash}",
                path.display(),
                r.campaign_hash
            );
        }
        out.insert(r.id.clone(), r);
    }
    Ok(out)
}

/// Removes temporary files a killed run left in `cases/`.
pub fn remove_leftovers(out: &Path) {
    if let Ok(entries) = std::fs::read_dir(cases_dir(out)) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with('.') {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn leftovers_are_ignored_and_foreign_cases_refused() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(cases_dir(d.path())).unwrap();
        std::fs::write(cases_dir(d.path()).join(".0001.json.tmp99"), b"{half").unwrap();
        let r = CaseResult {
            campaign_hash: "h1".into(),
            id: "0000".into(),
            index: 0,
            scenario: "s.toml".into(),
            values: vec![],
            status: CaseStatus::Pass,
            reason: String::new(),
            summary: None,
            verdicts: vec![],
            wall_s: 0.1,
        };
        write_case(d.path(), &r).unwrap();
        assert_eq!(read_cases(d.path(), "h1").unwrap().len(), 1);
        assert!(read_cases(d.path(), "h2")
            .unwrap_err()
            .to_string()
            .contains("belongs to campaign h1"));
        remove_leftovers(d.path());
        assert_eq!(std::fs::read_dir(cases_dir(d.path())).unwrap().count(), 1);
    }
}
