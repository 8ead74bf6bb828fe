//! A flood of 10,000 frames/s of unknown IDs on the bus does
//! not change the simulation thread's miss count. Runs the bench's real-time loop
//! (`dct_bench::realtime::run`, as `dct-bench run` does, built-in TCU on the virtual bus)
//! in pairs for the same simulated time, once plain and once with the flood, interleaved
//! (the order alternates per pair: plain-flood, flood-plain, ...) so that slow drifts of
//! the machine's load fall on both sides. Prints every run's deadline misses and what the
//! bench's rx thread and its sim thread saw of the bus, then the medians with and without
//! the flood, the paired differences with an exact sign-flip permutation test, and the load
//! average around every run. Prints figures; asserts nothing (timing on a shared machine is
//! noise, see README).
//!
//! The flood is sent from the TCU's node of the virtual bus (the only node `realtime::run`
//! hands out), by a thread of its own beside the TCU's link: every flood frame reaches the
//! bench's rx thread, which counts it and keeps it off the sim thread's queue.
//!
//! cargo run --release --example flood [-- [SECONDS] [--pairs N] [--rate HZ] [--scenario PATH]
//!     [--unprivileged] [--out DIR] [--retries N] [--quiet-wait S]]
//!
//! Defaults: 6 pairs of 10 s, 10,000 frames/s, bench-configs/scenarios/drive_60s.toml with
//! its own `[rt]` settings (SCHED_FIFO, pinned, spinning: as `dct-bench run`);
//! `--unprivileged` runs without real-time privileges and with a sleeping wait.
//!
//! Contention: on a shared machine another engineer's real-time process (a second
//! `dct-bench run` spinning under SCHED_FIFO on the same CPU, cyclictest) starves the sim
//! thread for seconds, whatever the bus carries. A sampler thread scans /proc every 100 ms
//! for SCHED_FIFO / SCHED_RR threads of other user-space processes; a run during which one
//! existed is *contended*. Before each pair the example waits up to `--quiet-wait` seconds
//! (default 60) for none to be left, and a pair with a contended run is run again, up to
//! `--retries` times (default 2). The statistics are given over the uncontended pairs and
//! over every run.

mod contention;
mod paired_stats;
mod report;

use anyhow::Context;
use contention::{loadavg, process_cpu_s, wait_for_quiet, Sampler};
use dct_bench::{realtime, replay};
use dct_can::{spawn_flood_on, FloodConfig};
use dct_rt::RtShared;
use dct_scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

struct Args {
    seconds: f64,
    rate_hz: f64,
    scenario: PathBuf,
    unprivileged: bool,
    out: PathBuf,
    /// Pairs of runs; every second pair runs the flood first, so that order effects cancel.
    pairs: usize,
    /// Reruns of a pair with a contended run.
    retries: usize,
    /// Longest wait for other real-time processes to go before a pair, s.
    quiet_wait_s: f64,
}

fn parse_args() -> anyhow::Result<Args> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut a = Args {
        seconds: 10.0,
        rate_hz: 10_000.0,
        scenario: root.join("bench-configs/scenarios/drive_60s.toml"),
        unprivileged: false,
        out: root.join("target/flood-example"),
        pairs: 6,
        retries: 2,
        quiet_wait_s: 60.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().with_context(|| format!("{name} needs a value"));
        match arg.as_str() {
            "--rate" => a.rate_hz = value("--rate")?.parse().context("--rate")?,
            "--scenario" => a.scenario = value("--scenario")?.into(),
            "--out" => a.out = value("--out")?.into(),
            "--unprivileged" => a.unprivileged = true,
            "--pairs" => a.pairs = value("--pairs")?.parse().context("--pairs")?,
            "--retries" => a.retries = value("--retries")?.parse().context("--retries")?,
            "--quiet-wait" => {
                a.quiet_wait_s = value("--quiet-wait")?.parse().context("--quiet-wait")?
            }
            s => a.seconds = s.parse().with_context(|| format!("not a duration: {s}"))?,
        }
    }
    if a.pairs == 0 {
        anyhow::bail!("--pairs must be at least 1");
    }
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.rate_hz.is_finite() && a.rate_hz >= 0.0) {
        anyhow::bail!("duration must be positive and the rate not negative");
    }
    Ok(a)
}

/// The figures of one run.
struct Row {
    name: String,
    flood: bool,
    ticks: u64,
    misses: u64,
    miss_rate: f64,
    max_consecutive: u64,
    max_lag_us: f64,
    wake_p99_us: f64,
    turnaround_p99_us: f64,
    sched_fifo: bool,
    /// Frames the flood thread sent.
    flood_sent: u64,
    /// Everything the bench's rx thread took off the bus.
    rx_frames: u64,
    /// Of those, unknown IDs: counted and dropped by the rx thread.
    rx_unknown: u64,
    /// Frames lost on a full rx queue.
    rx_queue_overflow: u64,
    /// Frames the sim thread took from its rx queue and decoded (the bench side's rx counts:
    /// applied + rejected + stale + invalid + foreign).
    sim_frames: u64,
    /// Unknown IDs that reached the sim thread's supervisor.
    sim_unknown: u64,
    /// Frames the sim thread's decoder refused (CRC, length, unknown ID).
    sim_rejected: u64,
    safe_state: bool,
    /// CPU time of the whole process during the run (all threads), s.
    cpu_s: f64,
    wall_s: f64,
    load_before: f64,
    load_after: f64,
    /// Other processes' real-time threads seen during the run ("comm[pid] FIFO 80").
    contenders: Vec<String>,
    /// Which attempt of its pair this run belongs to (0 = first).
    attempt: usize,
}

impl Row {
    fn contended(&self) -> bool {
        !self.contenders.is_empty()
    }
}

/// The run directory's name and the row's: "plain 3", "flood 3".
fn run_name(flood: bool, n: usize) -> (String, String) {
    let kind = if flood { "flood" } else { "plain" };
    (format!("{kind}-{n}"), format!("{kind} {n}"))
}

/// Run `n` of its kind (with the flood or without), attempt `attempt` of its pair: the
/// bench's real-time loop as `dct-bench run` makes it, with the contention sampler and the
/// load average around it.
fn one_run(
    a: &Args,
    scenario: &Scenario,
    flood: bool,
    n: usize,
    attempt: usize,
) -> anyhow::Result<Row> {
    let base = scenario
        .rt
        .clone()
        .unwrap_or_else(realtime::bench_rt_defaults);
    let (dir_name, name) = run_name(flood, n);
    let opts = realtime::RealtimeOptions {
        out: a.out.join(dir_name),
        duration_s: Some(a.seconds),
        live_status: false,
        unprivileged: a.unprivileged,
        plots: false,
        ..realtime::RealtimeOptions::default()
    };
    let rt = realtime::rt_config_for(scenario, base, &opts);
    let tcu = realtime::builtin_tcu(scenario, opts.tcu_cycle_ms)?;
    let sent = Arc::new(AtomicU64::new(0));
    let node = tcu_node_with_flood(tcu, flood.then_some(a.rate_hz), sent.clone());
    let load_before = loadavg();
    let sampler = Sampler::start().context("cannot start the sampler thread")?;
    let cpu0 = process_cpu_s();
    let r = realtime::run(
        scenario,
        &rt,
        &opts,
        realtime::TcuPlacement::Virtual(node),
        replay::bench_frames_for,
        RtShared::new(),
    )?;
    let around = Around {
        cpu_s: process_cpu_s() - cpu0,
        contenders: sampler.stop(),
        load_before,
        load_after: loadavg(),
        flood_sent: sent.load(Ordering::Relaxed),
    };
    Ok(Row::of_run(name, flood, attempt, &r, around))
}

/// The TCU node as `dct-bench run` builds it, plus (with `flood_rate_hz`) a flooder on the
/// same node for exactly as long as the TCU runs; the frames it sent end up in `sent`.
fn tcu_node_with_flood(
    tcu: realtime::TcuNode,
    flood_rate_hz: Option<f64>,
    sent: Arc<AtomicU64>,
) -> realtime::TcuNode {
    Box::new(move |env: realtime::TcuNodeEnv| {
        let flooder = match flood_rate_hz {
            Some(rate_hz) => {
                let cfg = FloodConfig {
                    rate_hz,
                    duration: None,
                    ..FloodConfig::default()
                };
                Some(spawn_flood_on(env.bus.clone(), cfg).context("cannot start the flood")?)
            }
            None => None,
        };
        let report = tcu(env);
        if let Some(f) = flooder {
            sent.store(f.stop(), Ordering::Relaxed);
        }
        report
    })
}

/// What was measured around a run rather than by it.
struct Around {
    cpu_s: f64,
    contenders: Vec<String>,
    load_before: f64,
    load_after: f64,
    flood_sent: u64,
}

impl Row {
    /// The row of run `r`: its timing, what the rx and sim threads saw of the bus, and
    /// what was measured around it.
    fn of_run(
        name: String,
        flood: bool,
        attempt: usize,
        r: &realtime::RealtimeRun,
        around: Around,
    ) -> Row {
        let t = &r.timing;
        let link = &r.summary.bus.link.counts;
        let bench = r.summary.bus.bench.as_ref();
        Row {
            name,
            flood,
            ticks: t.ticks,
            misses: t.deadline_misses,
            miss_rate: t.miss_rate,
            max_consecutive: t.max_consecutive_misses,
            max_lag_us: t.max_lag_us,
            wake_p99_us: t.wake_latency_us.p99,
            turnaround_p99_us: t.turnaround_us.p99,
            sched_fifo: t.grants.sched_fifo.granted,
            flood_sent: around.flood_sent,
            rx_frames: link.rx_frames,
            rx_unknown: link.rx_unknown_id,
            rx_queue_overflow: link.rx_queue_overflow,
            sim_frames: bench.map_or(0, |b| {
                b.rx.applied + b.rx.rejected + b.rx.stale + b.rx.invalid + b.rx.foreign
            }),
            sim_unknown: bench.map_or(0, |b| b.supervision.unknown_id),
            sim_rejected: bench.map_or(0, |b| b.rx.rejected),
            safe_state: r.summary.watchdog.safe_state_tick.is_some(),
            cpu_s: around.cpu_s,
            wall_s: t.wall_duration_s,
            load_before: around.load_before,
            load_after: around.load_after,
            contenders: around.contenders,
            attempt,
        }
    }
}

fn main() -> anyhow::Result<()> {
    let a = parse_args()?;
    let scenario = Scenario::load(&a.scenario)?;
    eprintln!(
        "{}: {} pair(s) of {} s simulated, flood {} frames/s{}; run dirs under {}",
        scenario.name,
        a.pairs,
        a.seconds,
        a.rate_hz,
        if a.unprivileged { ", unprivileged" } else { "" },
        a.out.display()
    );
    let (runs, pairs) = run_pairs(&a, &scenario)?;
    report::print_runs(&runs);
    report::print_comparisons(&runs, &pairs);
    report::print_bus_totals(&runs);
    report::print_cpu_and_load(&runs);
    Ok(())
}

/// A pair's two runs, as indices into the runs made, in the order they ran.
type Pair = (usize, usize);

/// Every run made, in order, and the indices (plain, flood or flood, plain) of each pair's
/// last attempt. A pair is run again while one of its runs was contended, up to
/// `--retries` times; every second pair runs the flood first.
fn run_pairs(a: &Args, scenario: &Scenario) -> anyhow::Result<(Vec<Row>, Vec<Pair>)> {
    let mut runs: Vec<Row> = Vec::new();
    let mut pairs: Vec<Pair> = Vec::new();
    for pair in 0..a.pairs {
        let order = if pair % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        for attempt in 0..=a.retries {
            wait_for_other_rt_threads(a.quiet_wait_s);
            let first = runs.len();
            for flood in order {
                let row = one_run(a, scenario, flood, pair + 1, attempt)?;
                report::print_progress(&row);
                runs.push(row);
            }
            let clean = !runs[first..].iter().any(Row::contended);
            if clean || attempt == a.retries {
                pairs.push((first, first + 1));
                break;
            }
        }
    }
    Ok((runs, pairs))
}

/// Waits up to `quiet_wait_s` for other processes' real-time threads to go; says which
/// are left.
fn wait_for_other_rt_threads(quiet_wait_s: f64) {
    let busy = wait_for_quiet(quiet_wait_s);
    if !busy.is_empty() {
        eprintln!(
            "  still real-time threads of other processes after {} s: {}",
            quiet_wait_s,
            busy.join(", ")
        );
    }
}

#[cfg(test)]
mod tests;
