//! Running cases: one case per worker thread, all cores, longest cases first; each case in
//! lockstep with no series (unless `--keep-runs`); a panic, a diverged plant or a failed
//! criterion is recorded with its reason and the campaign goes on; each result is written
//! atomically the moment its case ends.

use super::resolve::ResolvedCase;
use super::store::{write_case, CaseResult, CaseStatus};
use crate::streaming::StreamingRecorder;
use crate::summary::RunSummary;
use crate::{lockstep, plots, rundir, verdicts};
use dct_scenario::{judge_all, Outcome, PlantSpec, RunFacts, ScenarioOutcome, Verdict};
use indicatif::{ProgressBar, ProgressStyle};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// `--keep-runs` writes every this-many-th tick to a case's `series.csv` (1 kHz at 10 kHz).
pub const KEPT_SERIES_EVERY: usize = 10;

/// Workers for a campaign's cases: as many as asked for, by default one per core; at
/// least one.
pub fn jobs_or_every_core(requested: Option<usize>) -> usize {
    requested
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1)
}

/// How to run the cases.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    pub jobs: usize,
    /// Write each case's run directory (series, plots) under `runs/<id>/`.
    pub keep_runs: bool,
    pub quiet: bool,
}

thread_local! {
    /// The last panic on this thread (message and place), for the case's reason.
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// The first figure of a summary that is not finite, if any.
fn non_finite(s: &RunSummary) -> Option<String> {
    let mut figures: Vec<(String, f64)> = vec![
        (
            "final_vehicle_speed_km_h".into(),
            s.final_vehicle_speed_km_h,
        ),
        ("energy.work_in_j".into(), s.energy.work_in_j),
        ("energy.dissipated_j".into(), s.energy.dissipated_j),
    ];
    for p in &s.phases {
        figures.push((
            format!("phase `{}` rattle_index_w", p.name),
            p.rattle_index_w,
        ));
    }
    for sh in &s.shifts {
        for (k, v) in [
            ("duration_s", sh.duration_s),
            ("torque_interruption", sh.torque_interruption),
            ("clutch_slip_energy_j", sh.clutch_slip_energy_j),
            (
                "speed_oscillation_rms_rad_s",
                sh.speed_oscillation_rms_rad_s,
            ),
        ] {
            figures.push((format!("shift {}-{} {k}", sh.from, sh.to), v));
        }
    }
    for (m, ms) in &s.meshes {
        figures.push((format!("mesh {m} rms_x_m"), ms.rms_x_m));
    }
    figures
        .into_iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(k, v)| format!("{k} is {v}"))
}

/// Runs one case's scenario; with `keep` also writes its run directory there.
fn simulate(
    case: &ResolvedCase,
    keep: Option<&Path>,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<RunSummary> {
    let s = &case.scenario;
    if let Some(dir) = keep {
        std::fs::create_dir_all(dir)?;
        rundir::write_json(&dir.join("config.json"), s)?;
    }
    let summary = match &s.plant {
        PlantSpec::DriveLine { .. } => {
            if let Some(dir) = keep {
                let mut rec = StreamingRecorder::create(dir, s, Some(KEPT_SERIES_EVERY))?;
                let summary = lockstep::run_driveline_into(s, &mut rec, progress)
                    .map_err(anyhow::Error::msg)?;
                rec.finish(s, &summary)?;
                summary
            } else {
                lockstep::run_driveline_into(s, &mut lockstep::NoSeries, progress)
                    .map_err(anyhow::Error::msg)?
            }
        }
        PlantSpec::Rig { params } => {
            let (summary, rec) = lockstep::run_rig(s, progress).map_err(anyhow::Error::msg)?;
            if let Some(dir) = keep {
                rundir::write_rig_csv(&dir.join("series.csv"), &rec)?;
                plots::rig_plots(dir, params, &rec)?;
            }
            summary
        }
    };
    if let Some(dir) = keep {
        rundir::write_summary(dir, &summary)?;
    }
    Ok(summary)
}

fn status_of(verdicts: &[Verdict]) -> (CaseStatus, String) {
    let failed: Vec<String> = verdicts
        .iter()
        .filter(|v| v.fails_scenario() || v.outcome == Outcome::Invalid)
        .map(|v| format!("{}: {} {}", v.name, v.outcome.label(), v.detail))
        .collect();
    match ScenarioOutcome::of(verdicts) {
        ScenarioOutcome::Pass => (CaseStatus::Pass, String::new()),
        ScenarioOutcome::Fail => (CaseStatus::Fail, failed.join("; ")),
        ScenarioOutcome::BenchFault => (
            CaseStatus::Error,
            format!("bench fault: {}", failed.join("; ")),
        ),
    }
}

/// Runs one case to its result; never panics, never returns early.
pub fn run_case(
    case: &ResolvedCase,
    hash: &str,
    keep: Option<&Path>,
    progress: &mut dyn FnMut(f64),
) -> CaseResult {
    let started = std::time::Instant::now();
    LAST_PANIC.with(|p| p.borrow_mut().take());
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        simulate(case, keep, progress)
    }));
    let (status, reason, summary, verdicts) = match outcome {
        Err(_) => {
            let what = LAST_PANIC
                .with(|p| p.borrow_mut().take())
                .unwrap_or_else(|| "a panic".into());
            (CaseStatus::Error, format!("panicked: {what}"), None, vec![])
        }
        Ok(Err(e)) => (CaseStatus::Error, format!("{e:#}"), None, vec![]),
        Ok(Ok(summary)) => match non_finite(&summary) {
            Some(what) => (
                CaseStatus::Error,
                format!("non-finite result: {what}"),
                None,
                vec![],
            ),
            None => {
                let facts = RunFacts {
                    faults_not_injected: case.faults_not_injected,
                    ..verdicts::facts_from_summary(&summary)
                };
                let v = judge_all(&case.scenario.criteria, &facts);
                if let Some(dir) = keep {
                    let _ = verdicts::write_verdicts(dir, &case.scenario, &facts);
                }
                let (status, reason) = status_of(&v);
                (status, reason, Some(summary), v)
            }
        },
    };
    CaseResult {
        campaign_hash: hash.to_string(),
        id: case.id.clone(),
        index: case.index,
        scenario: case.base.clone(),
        values: case
            .values
            .iter()
            .map(|(p, v)| (p.clone(), serde_json::to_value(v).unwrap_or_default()))
            .collect(),
        status,
        reason,
        summary,
        verdicts,
        wall_s: started.elapsed().as_secs_f64(),
    }
}

fn progress_bar(total_ticks: u64, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total_ticks.max(1));
    pb.set_style(
        ProgressStyle::with_template(
            "{bar:40} {percent:>3}%  {msg}  elapsed {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// What the workers share.
struct Pool<'a> {
    order: Vec<&'a ResolvedCase>,
    hash: &'a str,
    opts: &'a RunOptions,
    pb: ProgressBar,
    tty: bool,
    next: AtomicUsize,
    done: AtomicUsize,
    failed: AtomicUsize,
    stop: AtomicBool,
    results: Mutex<Vec<CaseResult>>,
    write_error: Mutex<Option<anyhow::Error>>,
}

impl Pool<'_> {
    /// One worker: takes the next case until none is left (or a result could not be written).
    fn work(&self) {
        loop {
            let i = self.next.fetch_add(1, Ordering::SeqCst);
            if i >= self.order.len() || self.stop.load(Ordering::SeqCst) {
                return;
            }
            let case = self.order[i];
            let ticks = case.ticks();
            let mut reported = 0u64;
            let mut progress = |f: f64| {
                let now = (f.clamp(0.0, 1.0) * ticks as f64) as u64;
                self.pb.inc(now.saturating_sub(reported));
                reported = reported.max(now);
            };
            let keep = self
                .opts
                .keep_runs
                .then(|| self.opts.out.join("runs").join(&case.id));
            let r = run_case(case, self.hash, keep.as_deref(), &mut progress);
            self.pb.inc(ticks.saturating_sub(reported));
            if let Err(e) = write_case(&self.opts.out, &r) {
                self.stop.store(true, Ordering::SeqCst);
                *self.write_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                return;
            }
            self.report(case, &r);
            self.results
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .push(r);
        }
    }

    fn report(&self, case: &ResolvedCase, r: &CaseResult) {
        let n = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        if r.status != CaseStatus::Pass {
            self.failed.fetch_add(1, Ordering::SeqCst);
        }
        let total = self.order.len();
        let nf = self.failed.load(Ordering::SeqCst);
        self.pb
            .set_message(format!("{n}/{total} cases, {nf} failed"));
        // Without a terminal (CI, pod logs) a line per case is the progress.
        if r.status == CaseStatus::Error || (!self.tty && !self.opts.quiet) {
            let reason = if r.reason.is_empty() {
                String::new()
            } else {
                format!(": {}", r.reason)
            };
            self.pb.println(format!(
                "[{n}/{total}] case {} {} {:.2} s{reason}",
                case.describe(),
                r.status.as_str(),
                r.wall_s
            ));
        }
    }
}

/// Runs `cases` on `opts.jobs` workers; every result is on disk when this returns. An error
/// only when a result cannot be written (the campaign stops: results would be lost).
/// A work queue in cost order on scoped threads is all this needs (rayon's splitting would
/// not keep the longest-first order).
pub fn run_all(
    cases: &[&ResolvedCase],
    hash: &str,
    opts: &RunOptions,
) -> anyhow::Result<Vec<CaseResult>> {
    let mut order: Vec<&ResolvedCase> = cases.to_vec();
    // Longest first: the last case to start is a short one, so no core idles at the end.
    order.sort_by_key(|c| std::cmp::Reverse(c.ticks()));
    let total: u64 = order.iter().map(|c| c.ticks()).sum();
    let pool = Pool {
        pb: progress_bar(total, opts.quiet),
        tty: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        next: AtomicUsize::new(0),
        done: AtomicUsize::new(0),
        failed: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
        results: Mutex::new(Vec::with_capacity(order.len())),
        write_error: Mutex::new(None),
        order,
        hash,
        opts,
    };
    let previous_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        LAST_PANIC.with(|p| *p.borrow_mut() = Some(info.to_string().replace('\n', " ")));
    }));
    pool.pb.set_message(format!("0/{} cases", pool.order.len()));
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.max(1) {
            scope.spawn(|| pool.work());
        }
    });
    std::panic::set_hook(previous_hook);
    pool.pb.finish_and_clear();
    if let Some(e) = pool
        .write_error
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
    {
        return Err(e);
    }
    Ok(pool.results.into_inner().unwrap_or_else(|p| p.into_inner()))
}
