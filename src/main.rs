#![forbid(unsafe_code)]
use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use dct_bench::streaming::StreamingRecorder;
use dct_bench::{lockstep, realtime, replay, rundir, verdicts};
use dct_rt::RtShared;
use dct_scenario::{PlantSpec, Scenario, ScenarioFaults, ScenarioOutcome, TcuClock, TcuKind};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit codes of every command (README, "Exit codes").
const EXIT_CODES: &str = "Exit codes:
  0  done; every verdict passed (or the scenario has none); replay: every tick matched
  1  the TCU failed a criterion (sim, run); replay: a tick differs
  2  a user or setup error: bad command line, missing or broken file, unknown key, bad value,
     interface that cannot be opened, a run that cannot be replayed; one message, no backtrace
  3  run: a tick hung after a watchdog abort (hung.json written)
  4  no TCU criterion failed but the bench is at fault (verdicts INVALID: the bench fell
     silent longer than the TCU's timeouts, or deadline criteria failed)
  5  run --clock virtual: the TCU did not answer a step within --step-timeout-s, or broke the
     step protocol (wrong step, corrupt TCU_StepDone, frame count); step.json names the step,
     every report is written and no verdict is PASS
  6  run: stopped by SIGINT or SIGTERM before its end; every report is written, every verdict
     NOT JUDGED (criteria for the whole run say nothing about a part of it)
  101  a bug in dct-bench (a panic, with its backtrace under RUST_BACKTRACE=1): please report it";

/// Exit code of a user or setup error.
const EXIT_USER_ERROR: u8 = 2;

/// dct-bench: a real-time hardware-in-the-loop test bench for dual-clutch transmission TCUs.
#[derive(Parser)]
#[command(version, about, after_help = EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in lockstep (virtual time, as fast as possible) with the built-in TCU.
    Sim {
        /// Scenario file (bench-configs/scenarios/*.toml).
        scenario: PathBuf,
        /// Run directory to write (created).
        #[arg(long, default_value = "runs/sim")]
        out: PathBuf,
        /// Write every N-th tick to the time series.
        #[arg(long, default_value_t = 1)]
        series_every: usize,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Run a scenario in real time on the executive, the TCU on a bus (default: the
    /// built-in reference TCU on the in-process virtual bus, and the embedded run-up).
    /// Exits 0 when every verdict passed, 1 when the TCU failed a criterion, 4 when no TCU
    /// criterion failed but the bench is at fault (verdicts INVALID because the bench fell
    /// silent longer than the TCU's timeouts, or deadline criteria failed), 3 when a tick hung
    /// after a watchdog abort (hung.json written), 2 on a setup error, 5 when in virtual time
    /// (`--clock virtual`) the TCU did not answer a step or broke the step protocol.
    Run {
        /// Scenario file; none: the embedded default (the paper's run-up, strategy a).
        scenario: Option<PathBuf>,
        /// Run directory to write (default runs/<scenario>-<UTC timestamp>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Simulated seconds to run (default: the scenario's duration).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Wall period = simulated period x this, for bench and TCU (e.g. 40 in a slow VM).
        #[arg(long)]
        time_scale: Option<f64>,
        /// External TCU on this SocketCAN interface (no built-in TCU); with --clock virtual
        /// also `unix:NAME`, a host-only datagram pair to `dct-tcu --iface unix:NAME`.
        #[arg(long)]
        iface: Option<String>,
        /// Cycle of the built-in TCU, ms of simulated time.
        #[arg(long, default_value_t = 1.0)]
        tcu_cycle_ms: f64,
        /// Write every N-th tick to series.csv.
        #[arg(long, default_value_t = 10)]
        series_every: usize,
        /// Ask for no real-time privileges and sleep instead of spinning (shared machines).
        #[arg(long)]
        no_rt: bool,
        /// No speed / relative-motion / rattle-map plots.
        #[arg(long)]
        no_plots: bool,
        /// No live status line.
        #[arg(long)]
        quiet: bool,
        /// Deadline-miss criteria do not fail the run (shared or emulated machines; always
        /// so with DCT_IN_VM=1). The verdict says so.
        #[arg(long)]
        relax_timing: bool,
        /// As root: RT throttling off, the performance governor and movable IRQs off the
        /// sim CPU for the run, restored at its end (Ctrl-C and SIGTERM too; after a crash:
        /// `dct-bench doctor --restore`). Recorded in timing.json `tuning`.
        #[arg(long)]
        tune: bool,
        /// Whose time: `wall` (real time on the executive) or `virtual` (the bench is the
        /// time master, the TCU steps on BENCH_TimeSync; docs/bus.md). Default: the
        /// scenario's `[tcu] clock`, else wall.
        #[arg(long, value_parser = ["wall", "virtual"])]
        clock: Option<String>,
        /// Virtual time: wall seconds to wait for one TCU_StepDone before the run stops
        /// with exit code 5.
        #[arg(long, default_value_t = 10.0)]
        step_timeout_s: f64,
    },
    /// Check this machine for real-time runs: one row per check (the figure, what the bench
    /// needs, the fix), a 5 s probe on the executive, and a verdict line. Exits 0 when the
    /// rate holds, 1 when not.
    Doctor(dct_bench::doctor::DoctorArgs),
    /// Re-simulate a real-time run from its journal as fast as possible and check every
    /// tick bit for bit; exits 1 naming the first differing tick, 2 when it cannot replay.
    Replay {
        /// The run directory (config.json, journal.txt).
        run_dir: PathBuf,
    },
    /// Run a campaign (docs/campaigns.md): every case of a grid or sample of scenario, plant
    /// and TCU parameters in lockstep, on every core; results.csv, results.jsonl, report.md.
    /// Exits 0 when every case passed, 1 when one failed or gave no result, 2 when the
    /// campaign is invalid (then nothing runs).
    Sweep(dct_bench::campaign::SweepArgs),
    /// Merge the output directories of a sharded campaign (`sweep --shard K/N`) into OUT:
    /// every case exactly once, every shard the same campaign. Exit codes as `sweep`.
    Merge(dct_bench::campaign::MergeArgs),
    /// Reproduce the paper figure by figure (docs/paper.md): run-ups (a) and (b), the rig,
    /// smaller sweeps of the paper campaigns; writes OUT/paper.md and its plots. Exits 0
    /// when written and every row's explanation holds, 1 when a row needs review, 2 on error.
    Paper(dct_bench::paper::PaperArgs),
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(1000);
    pb.set_style(
        ProgressStyle::with_template(
            "{bar:40} {percent:>3}% sim  elapsed {elapsed_precise} eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// Prints the verdicts and the conclusion, writes verdicts.json / junit.xml.
fn judge(
    out: &Path,
    scenario: &Scenario,
    facts: &dct_scenario::RunFacts,
    timeout: Option<verdicts::TcuTimeout>,
) -> anyhow::Result<ScenarioOutcome> {
    let v = if scenario.criteria.is_empty() {
        Vec::new()
    } else {
        let v = verdicts::write_verdicts(out, scenario, facts).context("writing the verdicts")?;
        verdicts::print_verdicts(out, &v);
        v
    };
    println!(
        "{}",
        verdicts::closing_line(facts, &v, scenario.rate_hz, timeout)
    );
    Ok(if v.is_empty() && !facts.bench_faults.is_empty() {
        // No criterion to invalidate, but the run is still the bench's artefact.
        ScenarioOutcome::BenchFault
    } else {
        ScenarioOutcome::of(&v)
    })
}

fn sim(
    scenario_path: &Path,
    out: &Path,
    series_every: usize,
    quiet: bool,
) -> anyhow::Result<ScenarioOutcome> {
    let scenario = Scenario::load(scenario_path)?;
    dct_bench::memory::check_streaming(
        &format!(
            "{} (duration_s = {} s at {} Hz)",
            scenario_path.display(),
            scenario.duration_s,
            scenario.rate_hz
        ),
        scenario.ticks(),
        series_every,
        1,
        dct_bench::memory::available_bytes(),
        dct_bench::memory::available_disk_bytes(out),
    )
    .map_err(anyhow::Error::msg)?;
    let faults_not_injected = !ScenarioFaults::load(scenario_path)?.is_empty();
    if faults_not_injected {
        println!("note: [faults] are not injected in lockstep (no bus); use `dct-bench run`");
    }
    let facts = |s: &dct_bench::summary::RunSummary| dct_scenario::RunFacts {
        faults_not_injected,
        ..verdicts::facts_from_summary(s)
    };
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create run directory {}", out.display()))?;
    rundir::write_json(&out.join("config.json"), &scenario)?;
    let pb = progress_bar(quiet);
    let mut tick = |f: f64| pb.set_position((f * 1000.0) as u64);
    match &scenario.plant {
        PlantSpec::DriveLine { .. } => {
            // Streamed: the series go to disk as they come, memory does not grow with the run.
            let mut rec = StreamingRecorder::create(out, &scenario, Some(series_every))?;
            let summary = lockstep::run_driveline_into(&scenario, &mut rec, &mut tick)
                .map_err(anyhow::Error::msg)?;
            pb.finish_and_clear();
            rundir::write_summary(out, &summary)?;
            rec.finish(&scenario, &summary)
                .context("writing series and plots")?;
            print_summary(&summary, out);
            judge(out, &scenario, &facts(&summary), None)
        }
        PlantSpec::Rig { params } => {
            let (summary, rec) =
                lockstep::run_rig(&scenario, &mut tick).map_err(anyhow::Error::msg)?;
            pb.finish_and_clear();
            rundir::write_summary(out, &summary)?;
            rundir::write_rig_csv(&out.join("series.csv"), &rec)?;
            dct_bench::plots::rig_plots(out, params, &rec).context("writing plots")?;
            print_summary(&summary, out);
            judge(out, &scenario, &facts(&summary), None)
        }
    }
}

fn print_summary(s: &dct_bench::summary::RunSummary, out: &Path) {
    println!(
        "{}: {:.2} s simulated in {:.2} s wall ({:.1}x real time)",
        s.scenario,
        s.duration_s,
        s.wall_s,
        s.duration_s / s.wall_s.max(1e-9)
    );
    for sh in &s.shifts {
        println!(
            "  shift {}->{} {:.2}-{:.2} s, shaft-speed oscillation {:.2} rad/s rms",
            sh.from, sh.to, sh.t_start_s, sh.t_end_s, sh.speed_oscillation_rms_rad_s
        );
    }
    for p in &s.phases {
        println!(
            "  {:>14} {:5.2}-{:5.2} s  rattling: {}",
            p.name,
            p.t0_s,
            p.t1_s,
            p.rattling.join(" ")
        );
    }
    println!("run directory: {}", out.display());
}

/// UTC date and time as `YYYYmmdd-HHMMSS`, for run directories.
fn utc_stamp() -> String {
    chrono::Utc::now().format("%Y%m%d-%H%M%S").to_string()
}

struct RunArgs {
    scenario: Option<PathBuf>,
    out: Option<PathBuf>,
    opts: realtime::RealtimeOptions,
    iface: Option<String>,
    relax_timing: bool,
    clock: Option<String>,
    step_timeout_s: f64,
}

/// The run directory (given, or runs/<scenario>-<UTC time>) and the scenario file (given,
/// or the embedded default written into the run directory).
fn run_dir_and_scenario(args: &RunArgs) -> anyhow::Result<(PathBuf, PathBuf)> {
    let name = match &args.scenario {
        Some(p) => p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "run".into()),
        None => rundir::DEFAULT_SCENARIO_NAME.into(),
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{name}-{}", utc_stamp())));
    let scenario_path = match &args.scenario {
        Some(p) => p.clone(),
        None => {
            // The embedded files go into the run directory: what ran is kept with the run.
            let dir = out.join("default-scenario");
            rundir::write_default_scenario(&dir).with_context(|| {
                format!("cannot write the default scenario to {}", dir.display())
            })?
        }
    };
    Ok((out, scenario_path))
}

fn run(args: RunArgs) -> anyhow::Result<ScenarioOutcome> {
    let (out, scenario_path) = run_dir_and_scenario(&args)?;
    let scenario = Scenario::load(&scenario_path)?;
    let faults = ScenarioFaults::load(&scenario_path)?;
    let PlantSpec::DriveLine {
        tcu_kind,
        interface,
        clock,
        ..
    } = &scenario.plant
    else {
        bail!("{}: `run` needs a driveline scenario", scenario.name);
    };
    let iface = args.iface.or_else(|| match tcu_kind {
        TcuKind::External => interface.clone(),
        TcuKind::Builtin => None,
    });
    let mut opts = args.opts;
    opts.out = out;
    let base = scenario
        .rt
        .clone()
        .unwrap_or_else(realtime::bench_rt_defaults);
    let rt = realtime::rt_config_for(&scenario, base, &opts);
    let shared = RtShared::new();
    shared
        .install_signal_handlers()
        .context("cannot install the Ctrl-C / SIGTERM handlers")?;
    let virtual_clock = match args.clock.as_deref() {
        Some(c) => c == "virtual",
        None => *clock == TcuClock::Virtual,
    };
    if virtual_clock {
        let (f, t) = (&faults, args.step_timeout_s);
        use dct_bench::virtual_time::cli::{self, RunEnd};
        return match cli::run(&scenario, &rt, opts, iface, f, t, shared)? {
            RunEnd::Judged(outcome) => Ok(outcome),
            RunEnd::ProtocolError => std::process::exit(cli::EXIT_STEP_PROTOCOL),
            RunEnd::Stopped => std::process::exit(EXIT_STOPPED),
        };
    }
    run_on_the_wall_clock(
        &scenario,
        &rt,
        &opts,
        iface,
        &faults,
        args.relax_timing,
        shared,
    )
}

/// `run` on the (scaled) wall clock: the executive at the scenario's rate, the TCU built in
/// or on `iface`; the summary, the verdicts and how the run ended.
fn run_on_the_wall_clock(
    scenario: &Scenario,
    rt: &dct_rt::RtConfig,
    opts: &realtime::RealtimeOptions,
    iface: Option<String>,
    faults: &ScenarioFaults,
    relax_timing: bool,
    shared: std::sync::Arc<RtShared>,
) -> anyhow::Result<ScenarioOutcome> {
    let signals = shared.clone();
    let tcu = match iface {
        Some(i) if i.starts_with(dct_sil::unix_bus::PREFIX) => bail!(
            "--iface {i}: a Unix datagram pair carries the step protocol only; add --clock virtual (or use a CAN interface such as vcan0)"
        ),
        Some(i) => {
            if faults.tcu_silent_from_s.is_some() {
                println!(
                    "note: faults.tcu_silent_from_s applies to the built-in TCU only; silence an external one on its side (dct-tcu --silent-from-s)"
                );
            }
            realtime::TcuPlacement::Interface(i)
        }
        None => realtime::TcuPlacement::Virtual(realtime::builtin_tcu_silent_from(
            scenario,
            opts.tcu_cycle_ms,
            faults.tcu_silent_from_s,
        )?),
    };
    // The bench's frame faults (they change only what the TCU receives: the plant's
    // trajectory still replays from the journal of TCU frames).
    let bench_faults = faults.bench_config();
    let make_bench =
        move |_: &Scenario| dct_bench::bench_side::bench_frames_with(bench_faults.clone());
    let r = realtime::run(scenario, rt, opts, tcu, make_bench, shared)?;
    realtime::report::print_console_summary(&r);
    println!("run directory: {}", r.dir.display());
    if !faults.is_empty() {
        // config.json mirrors the scenario without its faults: keep them with the run.
        rundir::write_json(&r.dir.join("faults.json"), faults)?;
    }
    let facts = verdicts::realtime_facts(&r, verdicts::timing_relaxed(relax_timing));
    if let Some(why) = &facts.timing_relaxed {
        println!("  timing verdicts relaxed: {why}");
    }
    let reached_s = r.summary.run.duration_s;
    if let Some(why) = verdicts::stopped_by_signal(signals.stop_requested(), reached_s, scenario) {
        verdicts::judge_stopped(&r.dir, scenario, &facts, &why).context("writing the verdicts")?;
        std::process::exit(EXIT_STOPPED);
    }
    let timeout = r
        .summary
        .bench_faults
        .peer_timeouts
        .first()
        .map(|t| verdicts::TcuTimeout {
            timeout_ms: t.timeout_ms,
            tolerated_lag_ms: t.tolerated_lag_ms,
        });
    judge(&r.dir, scenario, &facts, timeout)
}

/// Exit code 0: every tick matched; 1: a tick differs; 2 ([`EXIT_USER_ERROR`]): the run
/// cannot be replayed.
fn replay_cmd(dir: &Path) -> i32 {
    match replay::replay_run_dir(dir, replay::bench_frames_for) {
        Ok(o) => {
            let speed = o.ticks as f64 / o.wall_s.max(1e-9);
            match o.first_mismatch {
                None => {
                    println!(
                        "replay: all {} ticks match bit for bit ({} frames, {:.0} ticks/s){}",
                        o.ticks,
                        o.frames,
                        speed,
                        if o.truncated {
                            " (journal without end line: the run was cut short)"
                        } else {
                            ""
                        }
                    );
                    0
                }
                Some(m) => {
                    eprintln!(
                        "replay: MISMATCH at tick {}: recorded digest {:016x}, replayed {:016x}; {}",
                        m.tick,
                        m.recorded,
                        m.replayed,
                        match &m.field {
                            Some(f) => format!("first differing field: {f}"),
                            None => "no field fingerprint differs (1 in 256 chance)".into(),
                        }
                    );
                    1
                }
            }
        }
        Err(e) => {
            eprintln!("replay: {e}");
            i32::from(EXIT_USER_ERROR)
        }
    }
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

/// `dct-bench run`'s and `sim`'s exit code when the TCU failed a criterion (or a required
/// criterion had nothing to judge).
const EXIT_TCU_FAILED: i32 = 1;
/// ... when no TCU criterion failed but the bench is at fault: verdicts INVALID because the
/// bench fell silent longer than the TCU's timeouts, or the bench's own criteria failed.
const EXIT_BENCH_FAULT: i32 = 4;
/// `dct-bench run`'s exit code when SIGINT or SIGTERM stopped the run before its end (every
/// report written, every verdict NOT JUDGED).
const EXIT_STOPPED: i32 = 6;

/// Exits with the scenario's code (the verdicts are written and printed by then).
fn exit_with(outcome: ScenarioOutcome) -> anyhow::Result<()> {
    match outcome {
        ScenarioOutcome::Pass => Ok(()),
        ScenarioOutcome::Fail => std::process::exit(EXIT_TCU_FAILED),
        ScenarioOutcome::BenchFault => std::process::exit(EXIT_BENCH_FAULT),
    }
}

/// A user error prints its chain of causes on one line (`{:#}`), never anyhow's backtrace
/// (RUST_BACKTRACE=1 is common in CI shells): backtraces are for panics, which are bugs.
fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::from(EXIT_USER_ERROR)
        }
    }
}

/// The error and its causes on one line, as `{:#}` prints them, but a cause whose text the
/// message before already holds (an error type that prints its source) is not repeated.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sim {
            scenario,
            out,
            series_every,
            quiet,
        } => {
            if series_every == 0 {
                bail!("--series-every must be at least 1");
            }
            exit_with(sim(&scenario, &out, series_every, quiet)?)
        }
        Command::Run {
            scenario,
            out,
            duration_s,
            time_scale,
            iface,
            tcu_cycle_ms,
            series_every,
            no_rt,
            no_plots,
            quiet,
            relax_timing,
            tune,
            clock,
            step_timeout_s,
        } => {
            if series_every == 0 {
                bail!("--series-every must be at least 1");
            }
            let ok = run(RunArgs {
                scenario,
                out,
                iface,
                relax_timing,
                clock,
                step_timeout_s,
                opts: realtime::RealtimeOptions {
                    duration_s,
                    time_scale,
                    series_every,
                    tcu_cycle_ms,
                    live_status: !quiet,
                    unprivileged: no_rt,
                    plots: !no_plots,
                    hung_exit_code: Some(realtime::HUNG_EXIT_CODE),
                    tune: tune.then(dct_rt::SysRoot::system),
                    ..realtime::RealtimeOptions::default()
                },
            })?;
            exit_with(ok)
        }
        Command::Replay { run_dir } => std::process::exit(replay_cmd(&run_dir)),
        Command::Doctor(a) => std::process::exit(dct_bench::doctor::main(&a)?),
        Command::Sweep(a) => std::process::exit(dct_bench::campaign::sweep_cmd(&a)),
        Command::Merge(a) => std::process::exit(dct_bench::campaign::merge_cmd(&a)),
        Command::Paper(a) => std::process::exit(dct_bench::paper::paper_cmd(&a)),
    }
}
