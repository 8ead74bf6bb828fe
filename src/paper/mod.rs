//! `dct-bench paper`: the paper's figures and claims, one by one, against this bench's runs
//! (docs/paper.md). It runs what it needs in lockstep (the run-ups (a) and (b) with the
//! reference calibration and with the paper-timeline calibration, the vehicle preset in 1st,
//! the Fig. 3 rig, and smaller sweeps of the shipped paper campaigns' axes through the
//! campaign library) and writes `paper.md`, its plots and each sweep's campaign report.

pub mod events;
pub mod figures;
pub mod markdown;
pub mod rattle_rows;
pub mod runs;
pub mod sensitivity;
pub mod timeline;

use anyhow::Context;
use std::path::{Path, PathBuf};

/// `dct-bench paper`.
#[derive(clap::Args, Debug, Clone)]
pub struct PaperArgs {
    /// Output directory (created): paper.md, the runs' plots, the sweeps' reports.
    #[arg(long, default_value = "runs/paper")]
    pub out: PathBuf,
    /// The bench-configs directory the scenarios and campaigns come from.
    #[arg(long, default_value = "bench-configs")]
    pub configs: PathBuf,
    /// Fewer sweep points (2 per sensitivity axis instead of 4-5): what the test runs.
    #[arg(long)]
    pub reduced: bool,
    /// Runs at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// How big the sweeps are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepSize {
    Full,
    Reduced,
}

/// What [`reproduce`] is asked to do.
#[derive(Debug, Clone)]
pub struct PaperOptions {
    pub out: PathBuf,
    pub configs: PathBuf,
    pub size: SweepSize,
    pub jobs: usize,
}

/// Everything the report says, as data (what the tests check).
pub struct PaperReport {
    pub rows: Vec<figures::Row>,
    pub timeline: timeline::Timeline,
    pub sweeps: Vec<sensitivity::Sweep>,
    /// `paper.md` as written.
    pub markdown: String,
}

impl PaperReport {
    /// Rows whose explanation was written for another outcome than this run's.
    pub fn unexplained(&self) -> Vec<&figures::Row> {
        self.rows.iter().filter(|r| !r.holds).collect()
    }
}

/// Runs everything and writes `out/paper.md` with its plots.
pub fn reproduce(opts: &PaperOptions) -> anyhow::Result<PaperReport> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let runs = runs::PaperRuns::run(&opts.configs, &opts.out, opts.jobs)?;
    let timeline = timeline::Timeline::of(&runs, &opts.configs)?;
    let mut rows = figures::rows(&runs, &timeline)?;
    let sweeps = sensitivity::run_all(&opts.configs, &opts.out, opts.size, opts.jobs)?;
    if let Some(lub) = sweeps.iter().find(|s| s.name == sensitivity::LUBRICATION) {
        rows.push(figures::lubrication_row(lub));
    }
    let markdown = markdown::render(&runs, &rows, &timeline, &sweeps, opts.size);
    std::fs::write(opts.out.join("paper.md"), &markdown)
        .with_context(|| format!("cannot write {}", opts.out.join("paper.md").display()))?;
    Ok(PaperReport {
        rows,
        timeline,
        sweeps,
        markdown,
    })
}

/// Runs `dct-bench paper`; the exit code: 0 written and every explanation holds, 1 written
/// but a row's outcome is not the one its explanation was written for (listed), 2 nothing
/// usable (a scenario or campaign missing or broken, a run that diverged).
pub fn paper_cmd(args: &PaperArgs) -> i32 {
    let jobs = crate::campaign::run::jobs_or_every_core(args.jobs);
    let opts = PaperOptions {
        out: args.out.clone(),
        configs: args.configs.clone(),
        size: if args.reduced {
            SweepSize::Reduced
        } else {
            SweepSize::Full
        },
        jobs,
    };
    match reproduce(&opts) {
        Ok(report) => {
            print!("{}", markdown::console_table(&report.rows));
            let out = Path::new(&opts.out).join("paper.md");
            let stale = report.unexplained();
            if stale.is_empty() {
                println!("paper report: {}", out.display());
                0
            } else {
                for r in &stale {
                    eprintln!(
                        "paper: {} ({}): the run gave another outcome than the one explained: {}",
                        r.figure, r.what, r.ours
                    );
                }
                println!("paper report: {} (rows to review)", out.display());
                1
            }
        }
        Err(e) => {
            eprintln!("paper: {e:#}");
            2
        }
    }
}
