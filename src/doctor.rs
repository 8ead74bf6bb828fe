//! `dct-bench doctor`: the machine check. The checks, the probe and the verdict live in
//! `dct_rt::doctor`; this module only picks the bench's settings, builds the probe's task
//! (the real plant and the bench's frames, stepped on the executive) and prints.

use crate::frames::BenchFrames;
use crate::frames::{BenchState, BenchStatus};
use crate::replay::{bench_frames_for, PlantCore};
use anyhow::Context;
use dct_rt::doctor::{self, checks, DoctorReport, Facts};
use dct_rt::{tune, RtConfig, SysRoot, TickContext, TickOutcome, TickTask};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Command-line options of `dct-bench doctor`.
#[derive(clap::Args, Debug, Clone)]
pub struct DoctorArgs {
    /// The rate to check, Hz.
    #[arg(long, default_value_t = 10_000)]
    pub rate_hz: u32,
    /// When the rate does not hold, also probe this one (0 = none).
    #[arg(long, default_value_t = 1000)]
    pub fallback_rate_hz: u32,
    /// The CPU the sim thread would use (default: the last allowed one, as `run`).
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Seconds of each probe on the executive.
    #[arg(long, default_value_t = 5.0)]
    pub probe_s: f64,
    /// Seconds of the spin floor.
    #[arg(long, default_value_t = 3.0)]
    pub floor_s: f64,
    /// Print the report as JSON (the typed `DoctorReport`).
    #[arg(long)]
    pub json: bool,
    /// As root: apply `run --tune`'s changes for the probes, restored before it exits.
    #[arg(long)]
    pub apply: bool,
    /// As root: put back what a tuned run that died (SIGKILL, crash) left changed.
    #[arg(long)]
    pub restore: bool,
}

/// The probe's tick: the plant of the default run-up stepped and the bench's frames built,
/// as a `dct-bench run` tick does without its queues.
struct PlantTick {
    core: PlantCore<BenchFrames>,
    frames: u64,
}

impl TickTask for PlantTick {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        let k = ctx.tick;
        let step = self.core.step(k);
        let status = BenchStatus {
            sim_time_s: ctx.sim_time_s(),
            deadline_misses: 0,
            state: BenchState::Running,
        };
        let mut n = 0;
        self.core
            .transmit(k, &step.driver, &status, &mut |_frame| n += 1);
        self.frames += n;
        TickOutcome::Continue
    }
    fn enter_safe_state(&mut self) {}
}

fn plant_tick() -> anyhow::Result<PlantTick> {
    let dir = tempfile_dir()?;
    let path = crate::rundir::write_default_scenario(&dir)
        .with_context(|| format!("cannot write the default scenario to {}", dir.display()))?;
    let scenario = dct_scenario::Scenario::load(&path)?;
    let bench = bench_frames_for(&scenario).map_err(anyhow::Error::msg)?;
    let core = PlantCore::new(&scenario, bench).map_err(anyhow::Error::msg)?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(PlantTick { core, frames: 0 })
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("dct-doctor-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    Ok(d)
}

/// The stall the TCU tolerates: the same limit as the stall detector of every real-time run
/// ([`crate::realtime::stall_watch`]), from the reference TCU's supervision of the bench's
/// messages (4 ms: BENCH_ClutchFb's 6 ms timeout less its 2 ms cycle).
pub fn tcu_limit() -> anyhow::Result<Option<doctor::TcuLimit>> {
    let timeouts = crate::realtime::stall_watch::reference_tcu_timeouts()?;
    Ok(
        dct_can::least_tolerant(&timeouts).map(|t| doctor::TcuLimit {
            message: t.message.clone(),
            timeout_us: t.timeout_us as f64,
            cycle_us: t.cycle_us as f64,
            tolerated_lag_us: t.tolerated_lag_us() as f64,
        }),
    )
}

/// `doctor --restore`: exit 0 when nothing is left tuned.
fn restore(root: &SysRoot) -> i32 {
    match tune::restore_from_state(root) {
        Ok(None) => {
            println!(
                "nothing to restore: no {}",
                root.path(tune::STATE_FILE).display()
            );
            0
        }
        Ok(Some(r)) => {
            for c in &r.changes {
                println!(
                    "{}: {} -> {} ({})",
                    c.what,
                    c.to,
                    c.from,
                    if c.restored == Some(true) {
                        "restored".to_string()
                    } else {
                        c.error.clone().unwrap_or_else(|| "NOT restored".into())
                    }
                );
            }
            i32::from(!r.all_restored())
        }
        Err(e) => {
            eprintln!("doctor --restore: {e}");
            1
        }
    }
}

fn rt_config(a: &DoctorArgs) -> RtConfig {
    let mut cfg = crate::realtime::bench_rt_defaults();
    cfg.rate_hz = a.rate_hz;
    cfg.cpu = a.cpu;
    cfg
}

/// The executive's settings the options ask for, with the probe lengths checked.
fn checked_rt_config(a: &DoctorArgs) -> anyhow::Result<RtConfig> {
    anyhow::ensure!(
        a.probe_s.is_finite() && a.probe_s > 0.0 && a.probe_s <= 60.0,
        "--probe-s must be within (0, 60]"
    );
    anyhow::ensure!(
        a.floor_s.is_finite() && a.floor_s >= 0.0 && a.floor_s <= 60.0,
        "--floor-s must be within [0, 60]"
    );
    let cfg = rt_config(a);
    cfg.validate().map_err(anyhow::Error::msg)?;
    Ok(cfg)
}

/// Probes the asked rate, then the fallback rate if the first does not hold (and none was
/// interrupted by `stop`): the probes and their verdicts, in that order.
fn probe_rates(
    a: &DoctorArgs,
    cfg: &RtConfig,
    stop: &AtomicBool,
    limit: Option<&doctor::TcuLimit>,
) -> anyhow::Result<(Vec<doctor::Probe>, Vec<doctor::RateVerdict>)> {
    let tolerated_lag_us = limit.map(|l| l.tolerated_lag_us);
    let mut probes = Vec::new();
    let mut verdicts = Vec::new();
    let mut rates = vec![a.rate_hz];
    if a.fallback_rate_hz > 0 && a.fallback_rate_hz < a.rate_hz {
        rates.push(a.fallback_rate_hz);
    }
    for (i, &rate) in rates.iter().enumerate() {
        if stop.load(Ordering::Relaxed)
            || (i > 0 && verdicts.iter().all(|v: &doctor::RateVerdict| v.holds))
        {
            break;
        }
        let c = RtConfig {
            rate_hz: rate,
            ..cfg.clone()
        };
        let p = doctor::probe::probe(plant_tick()?, &c, a.probe_s, tolerated_lag_us)
            .map_err(anyhow::Error::msg)?;
        verdicts.push(doctor::judge(&p, limit));
        probes.push(p);
    }
    Ok((probes, verdicts))
}

/// Runs the check; returns the exit code (0: the rate holds, 1: it does not).
pub fn main(a: &DoctorArgs) -> anyhow::Result<i32> {
    let root = SysRoot::system();
    if a.restore {
        return Ok(restore(&root));
    }
    let cfg = checked_rt_config(a)?;
    // Ctrl-C / SIGTERM: finish the phase in progress, restore, report what was measured.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("signal handler")?;
    }
    let cpu = doctor::candidate_cpu(&cfg);
    let mut tuning = if a.apply {
        let req = tune::TuneRequest::for_run(&cfg);
        Some(tune::Tuning::apply(&root, &req).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    let load_average = root.read("proc/loadavg").unwrap_or_default();
    let facts = Facts::gather(&root, cpu);
    let mut checks = checks::all(&facts, &doctor::plan_for(&cfg));
    checks.extend(doctor::stale_tuning(&root));
    let limit = tcu_limit()?;
    let spin_floor = if a.floor_s > 0.0 && !stop.load(Ordering::Relaxed) {
        Some(dct_rt::doctor::probe::spin_floor(&cfg, a.floor_s).map_err(anyhow::Error::msg)?)
    } else {
        None
    };
    let (probes, verdicts) = probe_rates(a, &cfg, &stop, limit.as_ref())?;
    let tuning = tuning.as_mut().map(|t| t.restore());
    let holds = verdicts.first().is_some_and(|v| v.holds);
    let mut verdict_line = doctor::verdict_line(&verdicts);
    if stop.load(Ordering::Relaxed) {
        verdict_line.push_str(" (interrupted)");
    }
    let report = DoctorReport {
        rate_hz: a.rate_hz,
        cpu,
        tcu_limit: limit,
        load_average,
        checks,
        facts,
        spin_floor,
        probes,
        verdicts,
        tuning,
        verdict_line,
        holds,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.to_text());
    }
    Ok(if holds { 0 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::tcu_limit;
    use crate::realtime::StallWatch;

    #[test]
    fn the_doctor_judges_against_the_stall_detectors_own_limit() {
        let limit = tcu_limit()
            .unwrap()
            .expect("the reference TCU supervises the bench");
        let watch = StallWatch::for_reference_tcu().unwrap().finish(1e-4);
        assert_eq!(watch.tolerated_lag_ms, Some(limit.tolerated_lag_us / 1e3));
        // BENCH_ClutchFb: 6 ms timeout less its 2 ms cycle.
        assert_eq!(limit.message, "BENCH_ClutchFb");
        assert_eq!(
            (limit.timeout_us, limit.cycle_us, limit.tolerated_lag_us),
            (6_000.0, 2_000.0, 4_000.0)
        );
    }
}
