//! The lockstep runs the report compares with the paper, run on a few threads, each with its
//! run directory (summary.json, plots) under the report's directory.

use crate::lockstep::{run_driveline, run_rig, LockstepRun};
use crate::summary::RunSummary;
use crate::{plots, rundir};
use anyhow::Context;
use dct_scenario::{PlantSpec, Scenario};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Scenario file stems (under `scenarios/`) of the runs, in [`PaperRuns`] order.
pub const RUNUP_A: &str = "runup_a";
pub const RUNUP_B: &str = "runup_b";
pub const TIMELINE_A: &str = "runup_a_paper_timeline";
pub const TIMELINE_B: &str = "runup_b_paper_timeline";
pub const VEHICLE_FIRST: &str = "first_gear_vehicle";
pub const RIG: &str = "rig_fig3";

/// One driveline run with its scenario.
pub struct Run {
    pub scenario: Scenario,
    pub run: LockstepRun,
}

impl Run {
    pub fn summary(&self) -> &RunSummary {
        &self.run.summary
    }
}

/// Every run the report needs.
pub struct PaperRuns {
    /// Run-ups with the reference calibration (the project's scenarios, unchanged).
    pub a: Run,
    pub b: Run,
    /// The same run-ups with the paper-timeline calibration.
    pub timeline_a: Run,
    pub timeline_b: Run,
    /// The vehicle preset in 1st (Fig. 4's We).
    pub vehicle_first: Run,
    /// The Fig. 3 rig's summary.
    pub rig: RunSummary,
    /// Where the runs' directories are.
    pub dir: PathBuf,
}

/// A scenario of the configs directory by file stem.
pub fn scenario_path(configs: &Path, stem: &str) -> PathBuf {
    configs.join("scenarios").join(format!("{stem}.toml"))
}

fn load(configs: &Path, stem: &str) -> anyhow::Result<Scenario> {
    Ok(Scenario::load(&scenario_path(configs, stem))?)
}

/// Runs one driveline scenario with recording and writes its run directory.
fn run_one(scenario: Scenario, dir: &Path) -> anyhow::Result<Run> {
    let run = run_driveline(&scenario, true, &mut |_| {})
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("running {}", scenario.name))?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    rundir::write_summary(dir, &run.summary)?;
    plots::driveline_plots(dir, &scenario, &run)
        .with_context(|| format!("plots of {}", scenario.name))?;
    Ok(Run { scenario, run })
}

impl PaperRuns {
    /// Loads every scenario first (a broken file stops before anything runs), then runs them
    /// on `jobs` threads, longest first.
    pub fn run(configs: &Path, out: &Path, jobs: usize) -> anyhow::Result<PaperRuns> {
        let stems = [RUNUP_A, RUNUP_B, TIMELINE_A, TIMELINE_B, VEHICLE_FIRST];
        let scenarios = stems
            .iter()
            .map(|s| load(configs, s))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let rig_scenario = load(configs, RIG)?;
        let slots: Vec<Mutex<Option<anyhow::Result<Run>>>> =
            stems.iter().map(|_| Mutex::new(None)).collect();
        let work: Vec<Mutex<Option<Scenario>>> =
            scenarios.into_iter().map(|s| Mutex::new(Some(s))).collect();
        let next = AtomicUsize::new(0);
        let dir = out.join("runs");
        std::thread::scope(|scope| {
            for _ in 0..jobs.clamp(1, stems.len()) {
                scope.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(stem) = stems.get(i) else { return };
                    let taken = work[i].lock().unwrap_or_else(|p| p.into_inner()).take();
                    if let Some(sc) = taken {
                        let r = run_one(sc, &dir.join(stem));
                        *slots[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
                    }
                });
            }
        });
        let mut done = slots.into_iter().map(|m| {
            m.into_inner()
                .unwrap_or_else(|p| p.into_inner())
                .unwrap_or_else(|| Err(anyhow::anyhow!("a run did not finish")))
        });
        let mut take = || {
            done.next()
                .unwrap_or_else(|| Err(anyhow::anyhow!("no run")))
        };
        let (a, b, timeline_a, timeline_b, vehicle_first) =
            (take()?, take()?, take()?, take()?, take()?);
        let rig = rig_summary(&rig_scenario, &dir.join(RIG))?;
        Ok(PaperRuns {
            a,
            b,
            timeline_a,
            timeline_b,
            vehicle_first,
            rig,
            dir,
        })
    }
}

fn rig_summary(scenario: &Scenario, dir: &Path) -> anyhow::Result<RunSummary> {
    let PlantSpec::Rig { params } = &scenario.plant else {
        anyhow::bail!("{}: not a rig scenario", scenario.name);
    };
    let (summary, rec) = run_rig(scenario, &mut |_| {}).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    rundir::write_summary(dir, &summary)?;
    plots::rig_plots(dir, params, &rec)?;
    Ok(summary)
}
