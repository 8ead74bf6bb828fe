//! The paper's sensitivities (crossing duration, pre-selection timing, lubrication) as
//! smaller sweeps of the shipped paper campaigns' axes, through the campaign library: the
//! campaign file is loaded, its axes cut down to the ones swept here with fewer values, every
//! case resolved and validated like `dct-bench sweep` does, run on the campaign's workers, and
//! its results.csv and report.md written under the report's directory.

use super::SweepSize;
use crate::campaign::design::Design;
use crate::campaign::spec::{AxisSpec, CampaignFile};
use crate::campaign::store::{self, CaseResult, CaseStatus};
use crate::campaign::{metrics, report, resolve, results, run};
use anyhow::Context;
use dct_scenario::PlantSpec;
use std::path::{Path, PathBuf};

/// The lubrication sweep's name.
pub const LUBRICATION: &str = "paper_lubrication_sweep";

/// One sweep: which shipped campaign, which axes with which values, what to show.
pub struct SweepSpec {
    /// Campaign name of the cut-down sweep (its directory).
    pub name: &'static str,
    /// What the paper says it varied.
    pub title: &'static str,
    /// The shipped campaign (under `campaigns/`) whose axes and base scenario it takes.
    pub campaign: &'static str,
    /// (axis path, full values, reduced values).
    pub axes: Vec<(&'static str, Vec<f64>, Vec<f64>)>,
    /// results.csv columns shown in the report's table.
    pub metrics: &'static [&'static str],
}

/// The three sweeps. Each keeps the run-up (a)'s nominal value among its full values (the
/// reference point of its table); the reduced set is two values per axis.
pub fn specs() -> Vec<SweepSpec> {
    vec![
        SweepSpec {
            name: "paper_crossing_duration",
            title: "rattle against the crossing duration (every shift's Cl1/Cl2 handover)",
            campaign: "paper_crossing_preselect",
            axes: vec![(
                "tcu.crossing_time_s",
                vec![0.15, 0.3, 0.45, 0.6],
                vec![0.15, 0.6],
            )],
            metrics: &[
                "rattle_energy_j",
                "rattle_index_w_max_crossing",
                "speed_oscillation_rms_rad_s_max",
                "shift_time_s_max",
            ],
        },
        SweepSpec {
            name: "paper_preselect_timing",
            title: "rattle against the pre-selection timing (lead of 2nd's synchronisation before the 1-2 upshift)",
            campaign: "paper_crossing_preselect",
            axes: vec![(
                "tcu.preselect_lead_s[0]",
                vec![0.4, 0.6, 0.8, 1.0, 1.25],
                vec![0.6, 1.25],
            )],
            metrics: &[
                "rattle_energy_j",
                "rattle_index_w_max_synchronising",
                "rattle_index_w_max_preselect",
                "shift_time_s_max",
            ],
        },
        SweepSpec {
            name: LUBRICATION,
            title: "rattle against lubrication: full (a = 2 mm) vs starved (a = 0.25 mm) meatus, at three oil temperatures (viscosities)",
            campaign: "paper_lubrication",
            axes: vec![
                ("plant.mesh.film_semi_length_m", vec![2e-3, 0.25e-3], vec![2e-3, 0.25e-3]),
                ("plant.oil.temperature_c", vec![20.0, 50.7, 100.0], vec![20.0, 50.7]),
            ],
            metrics: &["rattle_energy_j", "rattle_index_w_max", "impacts_g2", "impacts_g4"],
        },
    ]
}

/// One case of a sweep as the report shows it.
#[derive(Debug, Clone)]
pub struct SweepCase {
    /// The axis values, in axis order.
    pub values: Vec<f64>,
    pub status: CaseStatus,
    pub reason: String,
    /// The oil's dynamic viscosity in this case (Pa s).
    pub viscosity_pa_s: Option<f64>,
    /// The spec's metrics, in its order.
    pub metrics: Vec<Option<f64>>,
    /// Shifts completed.
    pub shifts: usize,
}

/// A sweep's outcome.
pub struct Sweep {
    pub name: &'static str,
    pub title: &'static str,
    /// The shipped campaign file it cut down.
    pub campaign_file: PathBuf,
    pub axis_paths: Vec<&'static str>,
    pub axis_labels: Vec<String>,
    pub metric_names: &'static [&'static str],
    pub cases: Vec<SweepCase>,
    /// The sweep's campaign directory (results.csv, report.md).
    pub dir: PathBuf,
}

impl Sweep {
    /// The case at these axis values (exactly as given to the sweep).
    pub fn case(&self, values: &[f64]) -> Option<&SweepCase> {
        self.cases.iter().find(|c| c.values == values)
    }
}

/// The shipped campaign cut down to `spec`'s axes and values.
fn cut_down(spec: &SweepSpec, file: CampaignFile, size: SweepSize) -> anyhow::Result<CampaignFile> {
    let mut axes = Vec::new();
    for (path, full, reduced) in &spec.axes {
        let shipped: &AxisSpec = file
            .axes
            .iter()
            .find(|a| a.path == *path)
            .with_context(|| format!("campaign `{}` has no axis `{path}`", file.name))?;
        let values = if size == SweepSize::Full {
            full
        } else {
            reduced
        };
        axes.push(AxisSpec {
            path: shipped.path.clone(),
            label: shipped.label.clone(),
            values: Some(values.iter().map(|v| toml::Value::Float(*v)).collect()),
            range: None,
            random: None,
            latin_hypercube: None,
        });
    }
    Ok(CampaignFile {
        name: spec.name.to_string(),
        description: format!("{} (dct-bench paper, from `{}`)", spec.title, file.name),
        axes,
        report: crate::campaign::spec::ReportSpec {
            metrics: spec.metrics.iter().map(|m| m.to_string()).collect(),
        },
        ..file
    })
}

fn viscosity(case: &resolve::ResolvedCase) -> Option<f64> {
    match &case.scenario.plant {
        PlantSpec::DriveLine {
            params, initial, ..
        } => Some(dct_model::DriveLine::new(params, initial).oil_viscosity_pa_s()),
        PlantSpec::Rig { .. } => None,
    }
}

fn as_case(r: &CaseResult, spec: &SweepSpec, viscosity_pa_s: Option<f64>) -> SweepCase {
    let all = results::case_metrics(r);
    let pick = |name: &str| all.iter().find(|(n, _)| *n == name).and_then(|(_, v)| *v);
    SweepCase {
        values: r.values.iter().filter_map(|(_, v)| v.as_f64()).collect(),
        status: r.status,
        reason: r.reason.clone(),
        viscosity_pa_s,
        metrics: spec.metrics.iter().map(|m| pick(m)).collect(),
        shifts: r
            .summary
            .as_ref()
            .map_or(0, |s| s.shifts.iter().filter(|s| s.completed).count()),
    }
}

/// Runs one sweep into `out/sweeps/<name>`.
pub fn run_sweep(
    spec: &SweepSpec,
    configs: &Path,
    out: &Path,
    size: SweepSize,
    jobs: usize,
) -> anyhow::Result<Sweep> {
    for m in spec.metrics {
        metrics::metric(m).with_context(|| format!("no results.csv column `{m}`"))?;
    }
    let source = configs
        .join("campaigns")
        .join(format!("{}.toml", spec.campaign));
    let campaign = resolve_cut_down(spec, &source, size)?;
    let dir = out.join("sweeps").join(spec.name);
    fresh_sweep_dir(&dir, &campaign.record)?;
    let done = run_cases(&campaign, &dir, jobs)?;
    let refs: Vec<&CaseResult> = done.iter().collect();
    write_results(&dir, &campaign.record, &refs)?;
    let swept = refs
        .iter()
        .map(|r| {
            let v = campaign
                .cases
                .iter()
                .find(|c| c.id == r.id)
                .and_then(viscosity);
            as_case(r, spec, v)
        })
        .collect();
    Ok(Sweep {
        name: spec.name,
        title: spec.title,
        campaign_file: source,
        axis_paths: spec.axes.iter().map(|(p, _, _)| *p).collect(),
        axis_labels: campaign
            .record
            .axes
            .iter()
            .map(|a| a.label.clone())
            .collect(),
        metric_names: spec.metrics,
        cases: swept,
        dir,
    })
}

/// The shipped campaign at `source` cut down to `spec` and every case resolved and
/// validated, as `dct-bench sweep` does.
fn resolve_cut_down(
    spec: &SweepSpec,
    source: &Path,
    size: SweepSize,
) -> anyhow::Result<resolve::ResolvedCampaign> {
    let file = cut_down(spec, CampaignFile::load(source)?, size)?;
    resolve::resolve(source, file).map_err(|errors| {
        anyhow::anyhow!(
            "{}: {} case(s) invalid: {}",
            spec.name,
            errors.len(),
            errors.join("; ")
        )
    })
}

/// `dir` emptied (or made) for the sweep's campaign `record`.
fn fresh_sweep_dir(dir: &Path, record: &resolve::CampaignRecord) -> anyhow::Result<()> {
    if dir.exists() {
        // A report directory is rewritten whole: results of another bench version or
        // calibration must not be mixed in.
        std::fs::remove_dir_all(dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    store::start_campaign_dir(dir, record)
}

/// Every case of `campaign` run quietly on `jobs` workers, without run directories; the
/// results in case order.
fn run_cases(
    campaign: &resolve::ResolvedCampaign,
    dir: &Path,
    jobs: usize,
) -> anyhow::Result<Vec<CaseResult>> {
    let cases: Vec<&resolve::ResolvedCase> = campaign.cases.iter().collect();
    let opts = run::RunOptions {
        out: dir.to_path_buf(),
        jobs,
        keep_runs: false,
        quiet: true,
    };
    let mut done = run::run_all(&cases, &campaign.record.hash, &opts)?;
    done.sort_by_key(|r| r.index);
    Ok(done)
}

/// The sweep's results.csv and report.md.
fn write_results(
    dir: &Path,
    record: &resolve::CampaignRecord,
    results: &[&CaseResult],
) -> anyhow::Result<()> {
    results::write(dir, record, results)?;
    let timing = report::Timing {
        lines: vec![format!(
            "{} cases, sum of case wall times {:.1} s",
            results.len(),
            results.iter().map(|r| r.wall_s).sum::<f64>()
        )],
    };
    report::write(dir, &Design::new(record, results.to_vec()), None, &timing)
}

/// Runs the three sweeps.
pub fn run_all(
    configs: &Path,
    out: &Path,
    size: SweepSize,
    jobs: usize,
) -> anyhow::Result<Vec<Sweep>> {
    specs()
        .iter()
        .map(|s| run_sweep(s, configs, out, size, jobs))
        .collect()
}
