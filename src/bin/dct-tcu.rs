//! dct-tcu: the reference TCU as its own process on a SocketCAN interface (vcan0, can0).
//!
//! ```text
//! dct-tcu --iface vcan0 --config bench-configs/tcu_reference.toml --strategy b \
//!         --time-scale 40 --duration-s 12 --candump tcu.log --report tcu.json
//! ```
//! The logic is `dct_tcu::can_tcu`; this file only parses arguments, opens the interface
//! and reports. Tests run the same node in process on a virtual bus
//! (`dct_tcu::can_tcu::node::run_node`). With `--clock virtual` the bench steps the TCU in
//! simulated time (`dct_tcu::can_tcu::sil_node`, docs/sil-client.md). Exit status: see
//! [`EXIT_CODES`].

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::{Parser, ValueEnum};

use dct_can::{Bus, FaultConfig, SocketCanBus};
use dct_signals::Codec;
use dct_sil::SilConfig;
use dct_tcu::can_tcu::node::{run_node, NodeOptions, NodeReport};
use dct_tcu::can_tcu::sil_node::{run_sil_node, SilOutcome};
use dct_tcu::can_tcu::{silent_from, CanTcu, CanTcuConfig};
use dct_tcu::{ShiftStrategy, TcuConfig};

const EXIT_CODES: &str = "Exit status:
  0  clean end: duration reached, SIGINT or SIGTERM; with --clock virtual the bench's final step
  1  internal error (report not written, signal handler)
  2  bad argument, config or interface
  3  --clock virtual: the bench is gone (no BENCH_TimeSync within --bench-timeout-s, or the
     interface went away); what the TCU last saw is printed
  4  --clock virtual: the bench broke the step protocol (corrupt or out-of-sequence TimeSync)";

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ClockMode {
    /// The (scaled) wall clock: the TCU runs on its own, like a real ECU.
    Wall,
    /// Stepped by the bench (BENCH_TimeSync / TCU_StepDone): simulated time only.
    Virtual,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Strategy {
    /// Pre-select the next gear just before each upshift (paper case a).
    A,
    /// Pre-select it as soon as the previous engagement has ended (paper case b).
    B,
}

/// The reference TCU on a CAN interface, speaking dbc/dct_bench.dbc.
#[derive(Parser, Debug)]
#[command(version, after_help = EXIT_CODES)]
struct Cli {
    /// SocketCAN interface (e.g. vcan0, can0); it must exist and be up. With --clock
    /// virtual also `unix:NAME` (a host-only datagram pair, docs/sil-client.md).
    #[arg(long)]
    iface: String,
    /// Where the TCU's time comes from.
    #[arg(long, value_enum, default_value_t = ClockMode::Wall)]
    clock: ClockMode,
    /// --clock virtual: no BENCH_TimeSync for this long (wall s) after a step: the bench
    /// is gone.
    #[arg(long, default_value_t = 10.0)]
    bench_timeout_s: f64,
    /// --clock virtual: the same before the first step (the bench may start later), wall s.
    #[arg(long, default_value_t = 60.0)]
    startup_timeout_s: f64,
    /// --clock virtual: poll the bus this long before blocking on it, wall us (0 = block at
    /// once). Polling keeps a VM's CPU awake between steps: waking a parked one is slow.
    #[arg(long, default_value_t = 1000)]
    poll_us: u32,
    /// TCU calibration.
    #[arg(long, default_value = "bench-configs/tcu_reference.toml")]
    config: PathBuf,
    /// Overrides the calibration's shift strategy.
    #[arg(long, value_enum)]
    strategy: Option<Strategy>,
    /// Wall seconds per TCU second: 40 when the bench runs in a VM 40 times slower than
    /// real time. Stretches the TCU's cycle, its frame periods and its timeouts alike.
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Stop after this much TCU time, s (default: until SIGINT or SIGTERM).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write every frame in both directions here, in `candump -L` format.
    #[arg(long)]
    candump: Option<PathBuf>,
    /// Write the run report (JSON) here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Another DBC instead of the embedded dbc/dct_bench.dbc. It must describe the frames
    /// this binary was built for (checked at start; each difference is named).
    #[arg(long)]
    dbc: Option<PathBuf>,
    /// Control cycle of the logic, µs of TCU time.
    #[arg(long, default_value_t = 1000)]
    cycle_us: u64,
    /// Faults on the TCU's own frames (TOML, `[[faults]]` as in scenarios), TCU time.
    #[arg(long)]
    faults: Option<PathBuf>,
    /// Fall silent from this TCU time on, s: every TCU frame dropped (the bench must go
    /// to its safe state).
    #[arg(long)]
    silent_from_s: Option<f64>,
}

/// A failure with the exit status it means.
struct Failure {
    code: u8,
    message: String,
}

fn usage(message: String) -> Failure {
    Failure { code: 2, message }
}

fn load_tcu(path: &Path, strategy: Option<Strategy>) -> Result<TcuConfig, Failure> {
    let mut cfg: TcuConfig = dct_scenario::load_toml(path).map_err(|e| usage(e.to_string()))?;
    match strategy {
        Some(Strategy::A) => cfg.strategy = ShiftStrategy::PreselectBeforeShift,
        Some(Strategy::B) => cfg.strategy = ShiftStrategy::PreselectAfterEngagement,
        None => {}
    }
    cfg.validate("tcu")
        .map_err(|e| usage(format!("{}: {e}", path.display())))?;
    Ok(cfg)
}

fn open_iface(iface: &str, clock: ClockMode) -> Result<Arc<dyn Bus>, Failure> {
    if clock == ClockMode::Virtual && iface.starts_with(dct_sil::unix_bus::PREFIX) {
        return dct_sil::open_iface(iface).map_err(|e| usage(e.to_string()));
    }
    SocketCanBus::open(iface)
        .map(|b| Arc::new(b) as Arc<dyn Bus>)
        .map_err(|e| {
            usage(format!(
                "cannot open CAN interface {iface}: {e}\n\
                 hint: a virtual one is made with\n  \
                 ip link add dev {iface} type vcan && ip link set up {iface}\n\
                 (needs the vcan kernel module; docs/vcan-vm.md runs it in a VM on kernels without CAN)"
            ))
        })
}

fn run(cli: Cli) -> Result<(), Failure> {
    check_time_options(&cli)?;
    let tcu = build_tcu(&cli)?;
    let bus = open_iface(&cli.iface, cli.clock)?;
    let log = open_candump(cli.candump.as_deref())?;
    let stop = stop_on_signals()?;
    if cli.clock == ClockMode::Virtual {
        return run_virtual(&cli, bus, tcu, log, &stop);
    }
    let opts = NodeOptions {
        time_scale: cli.time_scale,
        duration_s: cli.duration_s,
        ..NodeOptions::default()
    };
    tracing::info!(iface = %cli.iface, time_scale = cli.time_scale, "dct-tcu running");
    let report = run_node(bus, tcu, &opts, log, &stop).map_err(|e| usage(e.to_string()))?;
    print_node_report(&report);
    write_report(cli.report.as_deref(), &report)
}

/// `--time-scale` and `--duration-s`: wall clock only, and a usable scale.
fn check_time_options(cli: &Cli) -> Result<(), Failure> {
    if cli.clock == ClockMode::Virtual && (cli.time_scale != 1.0 || cli.duration_s.is_some()) {
        return Err(usage(
            "--time-scale and --duration-s apply to --clock wall only: in virtual time the \
             bench sets the pace and ends the run"
                .into(),
        ));
    }
    if !(cli.time_scale.is_finite() && cli.time_scale >= 1e-3) {
        return Err(usage(format!(
            "--time-scale must be a number >= 0.001, got {}",
            cli.time_scale
        )));
    }
    Ok(())
}

/// The TCU node: calibration, DBC, the faults on its own frames and `--silent-from-s`.
fn build_tcu(cli: &Cli) -> Result<CanTcu, Failure> {
    let tcu_cfg = load_tcu(&cli.config, cli.strategy)?;
    let codec = match &cli.dbc {
        Some(p) => Codec::from_path(p),
        None => Codec::embedded(),
    }
    .map_err(|e| usage(e.to_string()))?;
    let mut faults: FaultConfig = match &cli.faults {
        Some(p) => dct_scenario::load_toml(p).map_err(|e| usage(e.to_string()))?,
        None => FaultConfig::default(),
    };
    if let Some(t) = cli.silent_from_s {
        if !(t.is_finite() && t >= 0.0) {
            return Err(usage(format!(
                "--silent-from-s must be zero or positive, got {t}"
            )));
        }
        faults.faults.extend(silent_from(&codec, t).faults);
    }
    CanTcu::new(
        Arc::new(codec),
        tcu_cfg,
        CanTcuConfig {
            cycle_us: cli.cycle_us,
            faults,
            ..CanTcuConfig::default()
        },
    )
    .map_err(|e| usage(e.to_string()))
}

/// The candump log of the bus (`--candump`), if asked for.
fn open_candump(path: Option<&Path>) -> Result<Option<Box<dyn Write + Send>>, Failure> {
    Ok(match path {
        Some(p) => {
            let f = File::create(p)
                .map_err(|e| usage(format!("cannot create {}: {e}", p.display())))?;
            Some(Box::new(BufWriter::new(f)))
        }
        None => None,
    })
}

/// A flag that SIGINT and SIGTERM set: the node stops cleanly at its next cycle.
fn stop_on_signals() -> Result<Arc<AtomicBool>, Failure> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).map_err(|e| Failure {
            code: 1,
            message: format!("cannot install the signal handler: {e}"),
        })?;
    }
    Ok(stop)
}

/// The one-line summary of a wall-clock run.
fn print_node_report(report: &NodeReport) {
    let t = &report.tcu;
    println!(
        "dct-tcu: {:.3} s TCU time in {:.3} s wall on {}; link {:?}, phase {} in gear {}; \
         {} bench frames applied, {} refused, {} times lost",
        report.tcu_time_s,
        report.wall_s,
        report.link.iface,
        t.link,
        t.final_phase.name(),
        t.final_gear,
        t.counts.frames_applied,
        t.counts.frames_rejected,
        t.counts.lost_events,
    );
}

fn write_report(path: Option<&Path>, report: &impl serde::Serialize) -> Result<(), Failure> {
    let Some(p) = path else { return Ok(()) };
    let text = serde_json::to_string_pretty(report).map_err(|e| Failure {
        code: 1,
        message: format!("report: {e}"),
    })?;
    std::fs::write(p, text).map_err(|e| Failure {
        code: 1,
        message: format!("cannot write {}: {e}", p.display()),
    })
}

/// `--clock virtual`: the node stepped by the bench; the report is written however it ends.
fn run_virtual(
    cli: &Cli,
    bus: Arc<dyn Bus>,
    tcu: CanTcu,
    log: Option<Box<dyn Write + Send>>,
    stop: &AtomicBool,
) -> Result<(), Failure> {
    let config = SilConfig {
        bench_timeout_wall_s: cli.bench_timeout_s,
        startup_timeout_wall_s: cli.startup_timeout_s,
        poll_before_block_wall_us: cli.poll_us,
        ..SilConfig::default()
    };
    config.validate().map_err(usage)?;
    tracing::info!(iface = %cli.iface, "dct-tcu running in virtual time");
    let report = run_sil_node(bus, tcu, &config, log, stop);
    let t = &report.tcu;
    println!(
        "dct-tcu: {} steps, {:.3} s simulated time in {:.3} s wall on {}; ended: {:?}; \
         link {:?}, phase {} in gear {}; {} bench frames applied, {} refused, {} sent",
        report.sil.steps,
        report.tcu_time_s,
        report.wall_s,
        report.iface,
        report.outcome,
        t.link,
        t.final_phase.name(),
        t.final_gear,
        t.counts.frames_applied,
        t.counts.frames_rejected,
        report.sil.frames_sent,
    );
    write_report(cli.report.as_deref(), &report)?;
    let code = match report.outcome {
        SilOutcome::Final | SilOutcome::Stopped => return Ok(()),
        SilOutcome::BenchGone => 3,
        SilOutcome::ProtocolError => 4,
        SilOutcome::Failed => 1,
    };
    Err(Failure {
        code,
        message: report.error.unwrap_or_default(),
    })
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // --help and --version are not errors.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("dct-tcu: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
