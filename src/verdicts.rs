//! Verdicts: a run's facts judged against the scenario's criteria, written as `verdicts.json`
//! and `junit.xml` for CI systems.

use crate::realtime::RealtimeRun;
use crate::summary::RunSummary;
use dct_report::junit::{write_junit, JunitCase, JunitOutcome};
use dct_scenario::{
    judge_all, BenchFaultSource, LaunchFacts, Outcome, PhaseFacts, RunFacts, Scenario,
    ScenarioOutcome, ShiftFacts, Verdict,
};
use std::path::Path;

/// The facts a summary holds; bus and deadline counts are added by the caller that has them.
pub fn facts_from_summary(s: &RunSummary) -> RunFacts {
    RunFacts {
        shifts: s
            .shifts
            .iter()
            .map(|x| ShiftFacts {
                from: x.from,
                to: x.to,
                t_start_s: x.t_start_s,
                t_end_s: x.t_end_s,
                duration_s: x.duration_s,
                completed: x.completed,
                torque_interruption: x.torque_interruption,
                clutch_slip_energy_j: x.clutch_slip_energy_j,
                tie_up_nm: x.tie_up_nm,
                quality: x.quality,
            })
            .collect(),
        launches: s
            .launches
            .iter()
            .map(|l| LaunchFacts {
                t_start_s: l.t_start_s,
                t_end_s: l.t_end_s,
                completed: l.completed,
                clutch_slip_energy_j: l.clutch_slip_energy_j,
                quality: l.quality,
            })
            .collect(),
        phases: s
            .phases
            .iter()
            .map(|p| PhaseFacts {
                name: p.name.clone(),
                kind: p.kind.clone(),
                gear: p.gear,
                t0_s: p.t0_s,
                t1_s: p.t1_s,
                rattle_index_w: p.rattle_index_w,
            })
            .collect(),
        max_gear: s
            .phases
            .iter()
            .map(|p| p.gear)
            .chain(std::iter::once(s.final_gear))
            .max()
            .unwrap_or(0),
        ..RunFacts::default()
    }
}

/// Judges the scenario's criteria, writes `verdicts.json` and (when there are criteria)
/// `junit.xml`; returns the verdicts. A scenario without criteria gets an empty list.
pub fn write_verdicts(
    dir: &Path,
    scenario: &Scenario,
    facts: &RunFacts,
) -> anyhow::Result<Vec<Verdict>> {
    let verdicts = judge_all(&scenario.criteria, facts);
    write_judged(dir, scenario, &verdicts)?;
    Ok(verdicts)
}

/// A run that stopped before its end (a step-protocol error): no verdict may PASS on what
/// was never run; each passed one becomes NOT JUDGED with `why`. Failures stand.
pub fn cut_short(verdicts: &mut [Verdict], why: &str) {
    for v in verdicts.iter_mut().filter(|v| v.outcome == Outcome::Pass) {
        v.outcome = Outcome::NotJudged;
        v.reason = Some(format!("the run stopped before its end: {why}"));
    }
}

/// Why a run that reached `reached_s` of `scenario` is not judged, when a signal asked it to
/// stop (`signalled`) before its end; `None` when it ran to its end (a signal after the last
/// tick included).
pub fn stopped_by_signal(signalled: bool, reached_s: f64, scenario: &Scenario) -> Option<String> {
    let planned_s = scenario.duration_s;
    (signalled && reached_s + 0.5 * scenario.tick_s() < planned_s).then(|| {
        format!("stopped by SIGINT or SIGTERM at {reached_s:.3} s of the run's {planned_s:.3} s")
    })
}

/// A run stopped by the user before its end: a `reaches gear 4` would FAIL and a `max jerk`
/// PASS on what was never run, so every verdict becomes NOT JUDGED with `why`
/// ([`stopped_by_signal`]); the command exits with its own code, neither PASS nor FAIL.
pub fn not_judged(verdicts: &mut [Verdict], why: &str) {
    for v in verdicts.iter_mut() {
        v.outcome = Outcome::NotJudged;
        v.reason = Some(why.to_string());
    }
}

/// A run stopped by SIGINT or SIGTERM before its end: every verdict NOT JUDGED with `why`
/// ([`stopped_by_signal`]), written and printed with the STOPPED line.
pub fn judge_stopped(
    dir: &Path,
    scenario: &Scenario,
    facts: &RunFacts,
    why: &str,
) -> anyhow::Result<()> {
    let mut v = judge_all(&scenario.criteria, facts);
    not_judged(&mut v, why);
    write_judged(dir, scenario, &v)?;
    print_stopped(dir, &v, why);
    Ok(())
}

/// Writes `verdicts.json` and (when there are verdicts) `junit.xml`.
pub fn write_judged(dir: &Path, scenario: &Scenario, verdicts: &[Verdict]) -> anyhow::Result<()> {
    crate::rundir::write_json(&dir.join("verdicts.json"), &verdicts)?;
    if !verdicts.is_empty() {
        let cases: Vec<JunitCase> = verdicts
            .iter()
            .map(|v| JunitCase {
                name: v.name.clone(),
                classname: format!("scenario.{}", scenario.name),
                time_s: 0.0,
                outcome: junit_outcome(v),
            })
            .collect();
        write_junit(&dir.join("junit.xml"), &scenario.name, &cases)?;
    }
    Ok(())
}

/// The verdicts and the conclusion on the console.
pub fn print_verdicts(dir: &Path, verdicts: &[Verdict]) {
    println!("verdicts ({}):", dir.join("junit.xml").display());
    for line in verdict_lines(verdicts) {
        println!("{line}");
    }
    println!("{}", conclusion(verdicts));
}

/// The verdicts of a run stopped before its end ([`not_judged`]) and why none is judged.
pub fn print_stopped(dir: &Path, verdicts: &[Verdict], why: &str) {
    if !verdicts.is_empty() {
        println!("verdicts ({}):", dir.join("junit.xml").display());
        for line in verdict_lines(verdicts) {
            println!("{line}");
        }
    }
    println!(
        "STOPPED: {why}: criteria written for the whole run are not judged on a part of it \
         (every report written to {})",
        dir.display()
    );
}

/// How a verdict shows in JUnit: a failure only when the TCU failed (or a required
/// criterion had nothing to judge), an error when the bench invalidated it, skipped when it
/// did not apply or was optional with nothing to judge.
fn junit_outcome(v: &Verdict) -> JunitOutcome {
    let reason = v.reason.clone().unwrap_or_default();
    let figures = format!(
        "{:?}: measured {} against limit {}",
        v.kind,
        v.measured.map_or("nothing".into(), |m| m.to_string()),
        v.limit.map_or("-".into(), |l| l.to_string())
    );
    match v.outcome {
        Outcome::Pass => JunitOutcome::Passed,
        Outcome::Fail => JunitOutcome::Failed {
            message: v.detail.clone(),
            detail: figures,
        },
        Outcome::NotJudged if !v.optional => JunitOutcome::Failed {
            message: format!("NOT JUDGED: {}", v.detail),
            detail: reason,
        },
        Outcome::NotJudged | Outcome::Skipped => JunitOutcome::Skipped {
            message: format!("{}: {reason}", v.detail),
        },
        Outcome::Invalid => JunitOutcome::Error {
            message: format!("INVALID (bench fault): {reason}"),
            detail: format!("{}; {figures}", v.detail),
        },
    }
}

/// The facts of a real-time run: the summary's, plus deadline misses (timing report), E2E
/// errors the bench counted on the TCU's frames, the E2E faults the TCU noticed on the
/// bench's frames (the built-in TCU's own supervision counts; for an external TCU, the
/// times its `TCU_Status` fault flags came up) and the safe state (the watchdog's or the
/// bench fallback's). `timing_relaxed`: why deadline verdicts do not
/// bind (a VM), if they do not.
pub fn realtime_facts(run: &RealtimeRun, timing_relaxed: Option<String>) -> RunFacts {
    bus_run_facts(&run.summary, run.timing.deadline_misses, timing_relaxed)
}

/// [`realtime_facts`] from a bus run's summary: a real-time run's (its deadline misses from
/// the timing report) or a virtual-time run's (none: deadlines do not apply, `timing_relaxed`
/// says so; the step protocol's counter errors count as E2E errors).
pub fn bus_run_facts(
    s: &crate::realtime::RealtimeSummary,
    deadline_misses: u64,
    timing_relaxed: Option<String>,
) -> RunFacts {
    let bench = s.bus.bench.as_ref();
    let step_counter_errors = s.step.as_ref().map_or(0, |r| r.counter_errors);
    let e2e_errors = bench.map_or(0, |b| b.supervision.e2e_errors()) + step_counter_errors;
    // The built-in TCU's own count of what it refused; an external TCU only tells through
    // its status flags.
    let builtin_noticed = s.bus.tcu.as_ref().map(|t| t.tcu.supervision.e2e_errors());
    let fallback_safe = bench.map_or(0, |b| b.fallback.safe_events);
    RunFacts {
        deadline_misses,
        e2e_errors,
        tcu_detected_faults: builtin_noticed.unwrap_or(s.tcu_fault_reports),
        entered_safe_state: s.watchdog.safe_state_tick.is_some() || fallback_safe > 0,
        // The watchdog's entry has its tick; the bench fallback's has no time of its own.
        safe_state_at_s: s.watchdog.safe_state_tick.map(|k| k as f64 / s.run.rate_hz),
        bus: true,
        timing_relaxed,
        bench_faults: s.bench_faults.episodes.clone(),
        ..facts_from_summary(&s.run)
    }
}

/// Why deadline verdicts are relaxed in this environment: inside the vcan VM (`DCT_IN_VM=1`,
/// TCG emulation ~40x slower, vCPUs are host threads), or when asked (`--relax-timing`).
pub fn timing_relaxed(asked: bool) -> Option<String> {
    if std::env::var("DCT_IN_VM").is_ok_and(|v| v == "1") {
        Some("DCT_IN_VM=1: qemu TCG VM, deadlines there say nothing about real hardware".into())
    } else if asked {
        Some("--relax-timing: a shared, non-real-time machine".into())
    } else {
        None
    }
}

/// One line per verdict (PASS / FAIL / NOT JUDGED / SKIP / INVALID), for the console.
pub fn verdict_lines(verdicts: &[Verdict]) -> Vec<String> {
    verdicts
        .iter()
        .map(|v| {
            let why = match (&v.outcome, &v.reason) {
                (Outcome::Pass | Outcome::Fail, _) | (_, None) => String::new(),
                (_, Some(r)) => format!(" [{r}]"),
            };
            format!("  {:<10}  {}: {}{why}", v.outcome.label(), v.name, v.detail)
        })
        .collect()
}

/// The scenario's one-line conclusion, for the console.
pub fn conclusion(verdicts: &[Verdict]) -> String {
    let n = |o: Outcome| verdicts.iter().filter(|v| v.outcome == o).count();
    let failing = verdicts.iter().filter(|v| v.fails_scenario()).count();
    match ScenarioOutcome::of(verdicts) {
        ScenarioOutcome::Pass if n(Outcome::Skipped) == verdicts.len() => format!(
            "NOTHING JUDGED: none of the {} criteria applies to this run (see SKIP above)",
            verdicts.len()
        ),
        ScenarioOutcome::Pass => format!(
            "PASS: {} criteria{}",
            verdicts.len(),
            match n(Outcome::Skipped) {
                0 => String::new(),
                k => format!(" ({k} not applicable to this run)"),
            }
        ),
        ScenarioOutcome::Fail => format!(
            "FAILED: {failing} of {} criteria{}",
            verdicts.len(),
            match n(Outcome::Invalid) {
                0 => String::new(),
                k => format!(" ({k} more INVALID: the bench fell silent later in the run)"),
            }
        ),
        ScenarioOutcome::BenchFault => format!(
            "BENCH FAULT: {} of {} criteria INVALID, {} of the bench's own failed; the TCU \
             failed none that could be judged",
            n(Outcome::Invalid),
            verdicts.len(),
            verdicts
                .iter()
                .filter(|v| v.judges == dct_scenario::Judges::Bench && v.fails_scenario())
                .count()
        ),
    }
}

/// The TCU's least tolerant timeout on the bench's frames, for [`closing_line`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TcuTimeout {
    pub timeout_ms: f64,
    /// How late (ms) a frame of that message may be: the timeout less its cycle.
    pub tolerated_lag_ms: f64,
}

/// The run's last console line, in plain words: `PASS`, whose fault a failure is, or that
/// this machine could not hold the rate (never PASS when the bench invalidated a verdict).
pub fn closing_line(
    facts: &RunFacts,
    verdicts: &[Verdict],
    rate_hz: f64,
    timeout: Option<TcuTimeout>,
) -> String {
    let invalid = verdicts
        .iter()
        .filter(|v| v.outcome == Outcome::Invalid)
        .count();
    let rate = if rate_hz >= 1000.0 {
        format!("{} kHz", rate_hz / 1000.0)
    } else {
        format!("{rate_hz} Hz")
    };
    let advice = "see `dct-bench doctor`; for CI use `--clock virtual`";
    let worst = |source: BenchFaultSource| {
        facts
            .bench_faults
            .iter()
            .filter(|f| f.source == source)
            .map(|f| f.max_lag_ms)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    let (stall, late_frames, late_receipts) = (
        worst(BenchFaultSource::Tick),
        worst(BenchFaultSource::Link),
        worst(BenchFaultSource::Receive),
    );
    let outcome = if verdicts.is_empty() && !facts.bench_faults.is_empty() {
        ScenarioOutcome::BenchFault
    } else {
        ScenarioOutcome::of(verdicts)
    };
    let tolerance = timeout.map_or("unknown".into(), |t| {
        format!(
            "{} ms: a frame may be {} ms late",
            t.timeout_ms, t.tolerated_lag_ms
        )
    });
    match (outcome, stall, late_frames, late_receipts) {
        (ScenarioOutcome::Fail, ..) => format!(
            "FAIL: the TCU failed {} of {} criteria (see above)",
            verdicts.iter().filter(|v| v.fails_scenario()).count(),
            verdicts.len()
        ),
        (_, Some(stall_ms), _, _) => format!(
            "this machine could not hold {rate} (longest stall {stall_ms:.1} ms, the TCU's \
             timeout {tolerance}); {invalid} verdicts INVALID; {advice}"
        ),
        (_, None, Some(late_ms), _) => format!(
            "the bench's ticks were on time but its frames reached the bus up to {late_ms:.1} \
             ms late (the TCU's timeout {tolerance}); {invalid} verdicts INVALID; {advice}"
        ),
        (_, None, None, Some(late_ms)) => format!(
            "the bench's ticks were on time but it applied the TCU's frames up to {late_ms:.1} \
             ms after they arrived, past its own timeouts of them; {invalid} verdicts INVALID; \
             {advice}"
        ),
        (ScenarioOutcome::BenchFault, None, None, None) => format!(
            "this machine could not hold {rate} ({} deadline misses, over the scenario's \
             limit); {advice}",
            facts.deadline_misses
        ),
        (ScenarioOutcome::Pass, None, None, None) if verdicts.is_empty() => {
            "done: the scenario has no criteria to judge".into()
        }
        (ScenarioOutcome::Pass, None, None, None)
            if verdicts.iter().all(|v| v.outcome == Outcome::Skipped) =>
        {
            "NOTHING JUDGED: no criterion applies to this run".into()
        }
        (ScenarioOutcome::Pass, None, None, None) => "PASS".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dct_scenario::{BenchFault, CriterionKind, CriterionSpec};

    fn spec(kind: CriterionKind, limit: f64) -> CriterionSpec {
        CriterionSpec::with_limit(kind, limit)
    }

    fn criteria() -> Vec<CriterionSpec> {
        vec![
            spec(CriterionKind::MinGearReached, 2.0),
            spec(CriterionKind::MaxE2eErrors, 0.0),
            spec(CriterionKind::MaxDeadlineMisses, 100.0),
        ]
    }

    fn sound() -> RunFacts {
        RunFacts {
            phases: vec![PhaseFacts {
                name: "running 2".into(),
                kind: "running".into(),
                gear: 2,
                t0_s: 1.0,
                t1_s: 2.0,
                rattle_index_w: 0.1,
            }],
            max_gear: 2,
            bus: true,
            ..RunFacts::default()
        }
    }

    const TIMEOUT: Option<TcuTimeout> = Some(TcuTimeout {
        timeout_ms: 6.0,
        tolerated_lag_ms: 4.0,
    });

    #[test]
    fn the_closing_line_is_pass_only_on_a_sound_run() {
        let f = sound();
        let v = judge_all(&criteria(), &f);
        assert_eq!(closing_line(&f, &v, 10_000.0, TIMEOUT), "PASS");

        let mut stalled = sound();
        stalled.bench_faults = vec![
            BenchFault {
                start_s: 0.5,
                length_s: 0.01,
                max_lag_ms: 12.34,
                timeouts_crossed: vec!["BENCH_ClutchFb 6 ms".into()],
                ..BenchFault::default()
            },
            BenchFault {
                start_s: 3.0,
                length_s: 0.001,
                max_lag_ms: 5.0,
                timeouts_crossed: vec!["BENCH_ClutchFb 6 ms".into()],
                ..BenchFault::default()
            },
        ];
        let v = judge_all(&criteria(), &stalled);
        let line = closing_line(&stalled, &v, 10_000.0, TIMEOUT);
        assert_eq!(
            line,
            "this machine could not hold 10 kHz (longest stall 12.3 ms, the TCU's timeout 6 \
             ms: a frame may be 4 ms late); 2 verdicts INVALID; see `dct-bench doctor`; for CI \
             use `--clock virtual`"
        );
        assert!(!line.contains("PASS"));
        // Ticks on time, frames late on the bus: the link's fault, said as such.
        let mut late = sound();
        late.bench_faults = vec![BenchFault {
            start_s: 1.0,
            max_lag_ms: 4.5,
            source: BenchFaultSource::Link,
            ..BenchFault::default()
        }];
        let v = judge_all(&criteria(), &late);
        assert_eq!(
            closing_line(&late, &v, 10_000.0, TIMEOUT),
            "the bench's ticks were on time but its frames reached the bus up to 4.5 ms late \
             (the TCU's timeout 6 ms: a frame may be 4 ms late); 1 verdicts INVALID; see \
             `dct-bench doctor`; for CI use `--clock virtual`"
        );
        // Without criteria a stalled run is no PASS either.
        assert!(closing_line(&stalled, &[], 10_000.0, TIMEOUT).starts_with("this machine"));
        assert_eq!(
            closing_line(&sound(), &[], 10_000.0, TIMEOUT),
            "done: the scenario has no criteria to judge"
        );
    }

    #[test]
    fn the_closing_line_says_whose_fault_it_is() {
        let mut f = sound();
        f.e2e_errors = 3;
        let v = judge_all(&criteria(), &f);
        assert_eq!(
            closing_line(&f, &v, 10_000.0, TIMEOUT),
            "FAIL: the TCU failed 1 of 3 criteria (see above)"
        );
        let mut f = sound();
        f.deadline_misses = 500;
        let v = judge_all(&criteria(), &f);
        assert_eq!(
            closing_line(&f, &v, 1000.0, TIMEOUT),
            "this machine could not hold 1 kHz (500 deadline misses, over the scenario's \
             limit); see `dct-bench doctor`; for CI use `--clock virtual`"
        );
    }

    #[test]
    fn a_run_stopped_before_its_end_judges_nothing_one_stopped_after_its_last_tick_is_judged() {
        // The run-up: 10 s at 10 kHz.
        let runup = Scenario::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml"),
        )
        .expect("the run-up loads");
        assert_eq!(
            stopped_by_signal(true, 10.0, &runup),
            None,
            "ran to its end"
        );
        assert_eq!(stopped_by_signal(false, 2.5, &runup), None, "no signal");
        let why = stopped_by_signal(true, 2.5, &runup).expect("stopped early");
        assert!(why.contains("2.500 s of the run's 10.000 s"), "{why}");
        // A passing and a failing verdict both become NOT JUDGED: neither is evidence.
        let mut f = sound();
        f.e2e_errors = 3;
        let mut v = judge_all(&criteria(), &f);
        assert!(v.iter().any(|x| x.outcome == Outcome::Pass));
        assert!(v.iter().any(|x| x.outcome == Outcome::Fail));
        not_judged(&mut v, &why);
        assert!(v
            .iter()
            .all(|x| x.outcome == Outcome::NotJudged && x.reason.as_deref() == Some(why.as_str())));
    }
}
