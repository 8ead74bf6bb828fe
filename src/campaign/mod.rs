//! Campaigns: many lockstep cases from one file (`dct-bench sweep`), on every core, resumable
//! and sharded across machines, merged back (`dct-bench merge`). See docs/campaigns.md.
//!
//! Exit codes of both commands: 0 every case passed; 1 a case failed a criterion or gave no
//! result (recorded with its reason); 2 the campaign, its directories or the shards are not
//! usable (nothing, or not everything, ran).

pub mod axes;
pub mod design;
pub mod metrics;
pub mod report;
pub mod resolve;
pub mod results;
pub mod run;
pub mod shard;
pub mod spec;
pub mod store;

use anyhow::{bail, Context};
use resolve::CampaignRecord;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use store::{CaseResult, CaseStatus};

/// `dct-bench sweep`.
#[derive(clap::Args, Debug, Clone)]
pub struct SweepArgs {
    /// Campaign file (bench-configs/campaigns/*.toml).
    pub campaign: PathBuf,
    /// Cases run at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output directory (default runs/campaign-<name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep each case's run directory (series.csv, plots) under OUT/runs/<case>/.
    #[arg(long)]
    pub keep_runs: bool,
    /// Continue in an OUT that holds part of this campaign: run only the missing cases.
    #[arg(long)]
    pub resume: bool,
    /// Run only shard K of N (K 0-based; `auto/N`: K from JOB_COMPLETION_INDEX,
    /// SLURM_ARRAY_TASK_ID or DCT_SHARD_INDEX).
    #[arg(long)]
    pub shard: Option<String>,
    /// Resolve and validate every case, print how many, run nothing.
    #[arg(long)]
    pub check: bool,
    /// No progress bar, no per-case lines.
    #[arg(long)]
    pub quiet: bool,
}

/// `dct-bench merge`.
#[derive(clap::Args, Debug, Clone)]
pub struct MergeArgs {
    /// Output directory (created).
    pub out: PathBuf,
    /// The shards' output directories.
    #[arg(required = true)]
    pub shard_dirs: Vec<PathBuf>,
}

/// Runs `dct-bench sweep`; returns the exit code.
pub fn sweep_cmd(args: &SweepArgs) -> i32 {
    match sweep(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("sweep: {e:#}");
            2
        }
    }
}

/// Runs `dct-bench merge`; returns the exit code.
pub fn merge_cmd(args: &MergeArgs) -> i32 {
    match merge(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("merge: {e:#}");
            2
        }
    }
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// Prepares OUT for this campaign: refuses another campaign's directory, and results of an
/// earlier run unless resuming. Returns the cases already done.
fn prepare_out(
    out: &Path,
    record: &CampaignRecord,
    resume: bool,
) -> anyhow::Result<BTreeMap<String, CaseResult>> {
    if let Some(old) = store::read_record(out)? {
        if old.hash != record.hash {
            bail!(
                "{} holds another campaign (`{}`, hash {}), not this one (hash {}): use another --out",
                out.display(),
                old.name,
                &old.hash[..12],
                &record.hash[..12]
            );
        }
    }
    let done = store::read_cases(out, &record.hash)?;
    if !done.is_empty() && !resume {
        bail!(
            "{} already holds {} results of this campaign: --resume to run only the missing cases, or another --out",
            out.display(),
            done.len()
        );
    }
    store::remove_leftovers(out);
    store::start_campaign_dir(out, record)?;
    Ok(done)
}

/// The campaign file loaded and every case resolved, or the first errors printed.
fn load_campaign(path: &Path) -> anyhow::Result<resolve::ResolvedCampaign> {
    let file = spec::CampaignFile::load(path)?;
    match resolve::resolve(path, file) {
        Ok(c) => Ok(c),
        Err(errors) => {
            for e in errors.iter().take(20) {
                eprintln!("{e}");
            }
            bail!("{} case(s) are invalid; nothing ran", errors.len());
        }
    }
}

/// `--keep-runs`: refuses cases whose streamed series and plots the machine cannot hold.
fn check_kept_runs(
    args: &SweepArgs,
    mine: &[&resolve::ResolvedCase],
    jobs: usize,
) -> anyhow::Result<()> {
    let longest = mine.iter().map(|c| c.ticks()).max().unwrap_or(0);
    let concurrent = jobs.min(mine.len()).max(1) as u64;
    crate::memory::check_streaming(
        "--keep-runs",
        longest,
        run::KEPT_SERIES_EVERY,
        concurrent,
        crate::memory::available_bytes(),
        crate::memory::available_disk_bytes(args.out.as_deref().unwrap_or(Path::new("runs"))),
    )
    .map_err(anyhow::Error::msg)
}

fn sweep(args: &SweepArgs) -> anyhow::Result<i32> {
    let campaign = load_campaign(&args.campaign)?;
    let shard = match &args.shard {
        Some(s) => Some(shard::parse(s, &shard::env).map_err(anyhow::Error::msg)?),
        None => None,
    };
    let mine: Vec<&resolve::ResolvedCase> = campaign
        .cases
        .iter()
        .filter(|c| shard.is_none_or(|s| s.contains(c.index)))
        .collect();
    let jobs = run::jobs_or_every_core(args.jobs);
    if args.check {
        print_check(args, &campaign, shard, mine.len());
        return Ok(0);
    }
    if args.keep_runs {
        check_kept_runs(args, &mine, jobs)?;
    }
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("campaign-{}", campaign.record.name))
    });
    let done = prepare_out(&out, &campaign.record, args.resume)?;
    let pending: Vec<&resolve::ResolvedCase> = mine
        .iter()
        .copied()
        .filter(|c| !done.contains_key(&c.id))
        .collect();
    let load_before = load_average();
    let started = std::time::Instant::now();
    if !args.quiet {
        let counts = (mine.len(), pending.len(), jobs);
        print_start(
            &campaign.record.name,
            campaign.cases.len(),
            shard,
            counts,
            &out,
        );
    }
    let opts = run::RunOptions {
        out: out.clone(),
        jobs,
        keep_runs: args.keep_runs,
        quiet: args.quiet,
    };
    run::run_all(&pending, &campaign.record.hash, &opts)?;
    let wall = started.elapsed().as_secs_f64();
    let all = store::read_cases(&out, &campaign.record.hash)?;
    let results: Vec<&CaseResult> = mine.iter().filter_map(|c| all.get(&c.id)).collect();
    let counts = Counts {
        run: pending.len(),
        resumed: mine.len() - pending.len(),
        jobs,
        wall_s: wall,
    };
    let timing = write_run_info(&out, shard, &counts, &load_before, &results)?;
    let shard_line =
        shard.map(|s| format!("{s}: {} of {} cases", mine.len(), campaign.cases.len()));
    finish(
        &out,
        &campaign.record,
        results,
        shard_line.as_deref(),
        &timing,
    )
}

/// `--check`: the cases resolved (those of the shard too) and the campaign's hash.
fn print_check(
    args: &SweepArgs,
    campaign: &resolve::ResolvedCampaign,
    shard: Option<shard::Shard>,
    n_mine: usize,
) {
    println!(
        "{}: {} cases resolved and valid{} (hash {})",
        args.campaign.display(),
        campaign.cases.len(),
        shard
            .map(|s| format!(", {n_mine} in shard {s}"))
            .unwrap_or_default(),
        campaign.record.hash
    );
}

/// The line a sweep starts with: its cases (`mine` of them this shard's), how many are left
/// to run, on `jobs` workers, into `out`.
fn print_start(
    name: &str,
    n_cases: usize,
    shard: Option<shard::Shard>,
    (n_mine, n_pending, jobs): (usize, usize, usize),
    out: &Path,
) {
    eprintln!(
        "campaign `{name}`: {n_cases} cases{}, {n_pending} to run ({} done before) on {jobs} workers -> {}",
        shard
            .map(|s| format!(", shard {s}: {n_mine}"))
            .unwrap_or_default(),
        n_mine - n_pending,
        out.display()
    );
}

/// How many cases this run computed and took over, on how many workers, in what time.
struct Counts {
    run: usize,
    resumed: usize,
    jobs: usize,
    wall_s: f64,
}

/// `run.json`, and the report's timing lines.
fn write_run_info(
    out: &Path,
    shard: Option<shard::Shard>,
    c: &Counts,
    load_before: &str,
    results: &[&CaseResult],
) -> anyhow::Result<report::Timing> {
    let load_after = load_average();
    let run_info = serde_json::json!({
        "shard": shard.map(|s| s.to_string()),
        "jobs": c.jobs,
        "cases_run": c.run,
        "cases_resumed": c.resumed,
        "wall_s": c.wall_s,
        "load_average_before": load_before,
        "load_average_after": load_after,
    });
    store::write_atomic(
        &out.join("run.json"),
        &serde_json::to_vec_pretty(&run_info)?,
    )?;
    Ok(report::Timing {
        lines: vec![
            format!(
                "{} cases computed in {:.1} s wall on {} workers ({:.2} cases/s), {} taken from an earlier run",
                c.run,
                c.wall_s,
                c.jobs,
                c.run as f64 / c.wall_s.max(1e-9),
                c.resumed
            ),
            format!("sum of case wall times {:.1} s", results.iter().map(|r| r.wall_s).sum::<f64>()),
            format!("load average before {load_before}, after {load_after}"),
        ],
    })
}

/// Writes results and report of `results`, prints the tally; the exit code.
fn finish(
    out: &Path,
    record: &CampaignRecord,
    results: Vec<&CaseResult>,
    shard: Option<&str>,
    timing: &report::Timing,
) -> anyhow::Result<i32> {
    results::write(out, record, &results)?;
    let d = design::Design::new(record, results);
    report::write(out, &d, shard, timing)?;
    let count = |s: CaseStatus| d.cases.iter().filter(|c| c.status == s).count();
    let (p, f, e) = (
        count(CaseStatus::Pass),
        count(CaseStatus::Fail),
        count(CaseStatus::Error),
    );
    println!(
        "{} cases: {p} pass, {f} fail, {e} error; {} and {}",
        d.cases.len(),
        out.join("results.csv").display(),
        out.join("report.md").display()
    );
    Ok(if f + e > 0 { 1 } else { 0 })
}

/// Cases by id, each with the shard directory it came from.
type ShardCases = BTreeMap<String, (CaseResult, PathBuf)>;

/// The shards' campaign record (the same in all) and their cases by id, each with the shard
/// directory it came from; refused when shards differ or a case is in two of them.
fn gather_shards(shard_dirs: &[PathBuf]) -> anyhow::Result<(CampaignRecord, ShardCases)> {
    let mut record: Option<CampaignRecord> = None;
    let mut by_id: ShardCases = BTreeMap::new();
    let mut duplicates = Vec::new();
    for dir in shard_dirs {
        let r = store::read_record(dir)?.with_context(|| {
            format!(
                "{}: no campaign.json: not a campaign directory",
                dir.display()
            )
        })?;
        if let Some(first) = &record {
            if first.hash != r.hash {
                bail!(
                    "{} ran another campaign (hash {}) than {} (hash {}): every shard must run the same resolved campaign",
                    dir.display(),
                    &r.hash[..12],
                    shard_dirs[0].display(),
                    &first.hash[..12]
                );
            }
        }
        for (id, case) in store::read_cases(dir, &r.hash)? {
            if let Some((_, other)) = by_id.get(&id) {
                duplicates.push(format!(
                    "{id} (in {} and {})",
                    other.display(),
                    dir.display()
                ));
                continue;
            }
            by_id.insert(id, (case, dir.clone()));
        }
        record.get_or_insert(r);
    }
    let record = record.context("no shard directory given")?;
    if !duplicates.is_empty() {
        bail!(
            "{} case(s) are in more than one shard: {}",
            duplicates.len(),
            duplicates.join(", ")
        );
    }
    Ok((record, by_id))
}

fn merge(args: &MergeArgs) -> anyhow::Result<i32> {
    let (record, by_id) = gather_shards(&args.shard_dirs)?;
    let missing: Vec<&str> = record
        .cases
        .iter()
        .map(|c| c.id.as_str())
        .filter(|id| !by_id.contains_key(*id))
        .collect();
    if !missing.is_empty() {
        let shown: Vec<&str> = missing.iter().take(20).copied().collect();
        bail!(
            "{} of {} cases are in no shard (e.g. {}): run the missing shards, or resume them",
            missing.len(),
            record.cases.len(),
            shown.join(", ")
        );
    }
    std::fs::create_dir_all(store::cases_dir(&args.out))
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    if let Some(old) = store::read_record(&args.out)? {
        if old.hash != record.hash {
            bail!(
                "{} holds another campaign: use another OUT",
                args.out.display()
            );
        }
    }
    store::write_atomic(
        &args.out.join("campaign.json"),
        &serde_json::to_vec_pretty(&record)?,
    )?;
    for (case, _) in by_id.values() {
        store::write_case(&args.out, case)?;
    }
    let results: Vec<&CaseResult> = record
        .cases
        .iter()
        .filter_map(|c| by_id.get(&c.id).map(|(r, _)| r))
        .collect();
    let timing = report::Timing {
        lines: vec![
            format!("merged from {} shard directories", args.shard_dirs.len()),
            format!(
                "sum of case wall times {:.1} s",
                results.iter().map(|r| r.wall_s).sum::<f64>()
            ),
        ],
    };
    finish(&args.out, &record, results, None, &timing)
}
