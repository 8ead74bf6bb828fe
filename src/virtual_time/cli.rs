//! `dct-bench run --clock virtual`: the run, the console lines and the verdicts.

use super::{builtin_peer, VirtualOptions, VirtualRun, VirtualTcu};
use crate::realtime::{self, RealtimeOptions};
use crate::verdicts;
use anyhow::Context;
use dct_rt::{RtConfig, RtShared};
use dct_scenario::{judge_all, Scenario, ScenarioFaults, ScenarioOutcome};
use std::sync::Arc;
use std::time::Duration;

/// `dct-bench run`'s exit code when the TCU broke the step protocol or did not answer a
/// step in time (step.json names the step): the TCU's fault, but not a criterion it failed.
pub const EXIT_STEP_PROTOCOL: i32 = 5;

/// Why deadline verdicts do not apply in virtual time.
pub const NO_DEADLINES: &str =
    "virtual time: no wall-clock deadlines, deadline criteria do not apply";

/// How the command ended.
pub enum RunEnd {
    /// The run reached its end and was judged.
    Judged(ScenarioOutcome),
    /// The step protocol failed: exit [`EXIT_STEP_PROTOCOL`], no verdict PASS.
    ProtocolError,
    /// SIGINT or SIGTERM stopped the run between two steps before its end: nothing judged.
    Stopped,
}

/// Runs `scenario` in virtual time (the built-in TCU in process, or the TCU on `iface`),
/// prints the summary and the verdicts, writes every report.
pub fn run(
    scenario: &Scenario,
    rt: &RtConfig,
    base: RealtimeOptions,
    iface: Option<String>,
    faults: &ScenarioFaults,
    step_timeout_s: f64,
    shared: Arc<RtShared>,
) -> anyhow::Result<RunEnd> {
    if !(step_timeout_s.is_finite() && step_timeout_s > 0.0) {
        anyhow::bail!(
            "--step-timeout-s must be a positive number of seconds, got {step_timeout_s}"
        );
    }
    let step_timeout = Duration::from_secs_f64(step_timeout_s);
    let tcu = match iface {
        Some(i) => VirtualTcu::Interface(i),
        None => VirtualTcu::InProcess(builtin_peer(
            realtime::builtin_can_tcu(scenario, base.tcu_cycle_ms, faults.tcu_silent_from_s)?,
            step_timeout,
            rt.virtual_poll(),
        )),
    };
    let bench_faults = faults.bench_config();
    let make_bench = move |_: &Scenario| crate::bench_side::bench_frames_with(bench_faults.clone());
    let opts = VirtualOptions { base, step_timeout };
    let signals = shared.clone();
    let r = super::run(scenario, rt, &opts, tcu, make_bench, shared)?;
    print_summary(&r);
    if !faults.is_empty() {
        crate::rundir::write_json(&r.dir.join("faults.json"), faults)?;
    }
    let facts = verdicts::bus_run_facts(&r.summary, 0, Some(NO_DEADLINES.into()));
    let reached_s = r.summary.run.duration_s;
    let signalled = r.error.is_none() && signals.stop_requested();
    if let Some(why) = verdicts::stopped_by_signal(signalled, reached_s, scenario) {
        verdicts::judge_stopped(&r.dir, scenario, &facts, &why).context("writing the verdicts")?;
        return Ok(RunEnd::Stopped);
    }
    let mut v = judge_all(&scenario.criteria, &facts);
    if let Some(e) = &r.error {
        verdicts::cut_short(&mut v, &e.to_string());
    }
    verdicts::write_judged(&r.dir, scenario, &v).context("writing the verdicts")?;
    if !v.is_empty() {
        verdicts::print_verdicts(&r.dir, &v);
    }
    if let Some(e) = &r.error {
        eprintln!(
            "error: virtual time: {e} (reports written to {})",
            r.dir.display()
        );
    }
    Ok(match r.error {
        Some(_) => RunEnd::ProtocolError,
        None => RunEnd::Judged(ScenarioOutcome::of(&v)),
    })
}

fn print_summary(r: &VirtualRun) {
    let s = &r.summary;
    println!(
        "{}: {:.3} s simulated, virtual time, stop: {:?}",
        s.run.scenario, s.run.duration_s, s.watchdog.stop_reason
    );
    if let Some(step) = &s.step {
        println!("{}", step.line());
    }
    println!("{}", crate::realtime::report::final_line(s));
    if let Some(e) = &s.journal.error {
        eprintln!("warning: journal: {e}");
    }
    if let Some(e) = &s.bus.tcu_error {
        eprintln!("warning: {e}");
    }
    println!("run directory: {}", r.dir.display());
}
