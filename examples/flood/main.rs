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

use anyhow::Context;
use contention::{loadavg, process_cpu_s, wait_for_quiet, Sampler};
use dct_bench::{realtime, replay};
use dct_can::{spawn_flood_on, FloodConfig};
use dct_rt::RtShared;
use dct_scenario::Scenario;
use paired_stats::{hodges_lehmann, median, range, sign_test_p, wilcoxon_p};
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
    let opts = realtime::RealtimeOptions {
        out: a
            .out
            .join(format!("{}-{n}", if flood { "flood" } else { "plain" })),
        duration_s: Some(a.seconds),
        live_status: false,
        unprivileged: a.unprivileged,
        plots: false,
        ..realtime::RealtimeOptions::default()
    };
    let rt = realtime::rt_config_for(scenario, base, &opts);
    let tcu = realtime::builtin_tcu(scenario, opts.tcu_cycle_ms)?;
    let sent = Arc::new(AtomicU64::new(0));
    let rate_hz = a.rate_hz;
    let sent_in = sent.clone();
    // The TCU node as `dct-bench run` builds it, plus (for the flood run) a flooder on the
    // same node for exactly as long as the TCU runs.
    let node: realtime::TcuNode = Box::new(move |env: realtime::TcuNodeEnv| {
        let flooder = if flood {
            let cfg = FloodConfig {
                rate_hz,
                duration: None,
                ..FloodConfig::default()
            };
            Some(spawn_flood_on(env.bus.clone(), cfg).context("cannot start the flood")?)
        } else {
            None
        };
        let report = tcu(env);
        if let Some(f) = flooder {
            sent_in.store(f.stop(), Ordering::Relaxed);
        }
        report
    });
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
    let cpu_s = process_cpu_s() - cpu0;
    let contenders = sampler.stop();
    let t = &r.timing;
    let link = &r.summary.bus.link.counts;
    let bench = r.summary.bus.bench.as_ref();
    Ok(Row {
        name: format!("{} {n}", if flood { "flood" } else { "plain" }),
        flood,
        ticks: t.ticks,
        misses: t.deadline_misses,
        miss_rate: t.miss_rate,
        max_consecutive: t.max_consecutive_misses,
        max_lag_us: t.max_lag_us,
        wake_p99_us: t.wake_latency_us.p99,
        turnaround_p99_us: t.turnaround_us.p99,
        sched_fifo: t.grants.sched_fifo.granted,
        flood_sent: sent.load(Ordering::Relaxed),
        rx_frames: link.rx_frames,
        rx_unknown: link.rx_unknown_id,
        rx_queue_overflow: link.rx_queue_overflow,
        sim_frames: bench.map_or(0, |b| {
            b.rx.applied + b.rx.rejected + b.rx.stale + b.rx.invalid + b.rx.foreign
        }),
        sim_unknown: bench.map_or(0, |b| b.supervision.unknown_id),
        sim_rejected: bench.map_or(0, |b| b.rx.rejected),
        safe_state: r.summary.watchdog.safe_state_tick.is_some(),
        cpu_s,
        wall_s: t.wall_duration_s,
        load_before,
        load_after: loadavg(),
        contenders,
        attempt,
    })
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
    // Every run made, in order; `pairs` holds the index of each pair's last attempt.
    let mut runs: Vec<Row> = Vec::new();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for pair in 0..a.pairs {
        let order = if pair % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        for attempt in 0..=a.retries {
            let busy = wait_for_quiet(a.quiet_wait_s);
            if !busy.is_empty() {
                eprintln!(
                    "  still real-time threads of other processes after {} s: {}",
                    a.quiet_wait_s,
                    busy.join(", ")
                );
            }
            let first = runs.len();
            for flood in order {
                let row = one_run(&a, &scenario, flood, pair + 1, attempt)?;
                eprintln!(
                    "  {:<9} try {} misses {:>7}  load {:.2} -> {:.2}{}",
                    row.name,
                    attempt + 1,
                    row.misses,
                    row.load_before,
                    row.load_after,
                    if row.contended() {
                        format!("  CONTENDED by {}", row.contenders.join(", "))
                    } else {
                        String::new()
                    }
                );
                runs.push(row);
            }
            let clean = !runs[first..].iter().any(Row::contended);
            if clean || attempt == a.retries {
                pairs.push((first, first + 1));
                break;
            }
        }
    }

    println!(
        "{:<9} {:>3} {:>7} {:>8} {:>7} {:>5} {:>9} {:>8} {:>8} {:>5} | {:>7} {:>7} {:>7} {:>4} | {:>6} {:>6} {:>6} | {:>6} {:>6} {:>11}",
        "run", "try", "ticks", "misses", "rate", "maxc", "maxlag_us", "wake99", "turn99", "fifo",
        "flood", "rx_all", "rx_unk", "rxov", "sim_fr", "sim_uk", "sim_rj", "cpu_s", "wall_s",
        "load1"
    );
    for r in &runs {
        println!(
            "{:<9} {:>3} {:>7} {:>8} {:>7.1e} {:>5} {:>9.0} {:>8.1} {:>8.1} {:>5} | {:>7} {:>7} {:>7} {:>4} | {:>6} {:>6} {:>6} | {:>6.2} {:>6.2} {:>5.2}-{:<5.2}{}{}",
            r.name,
            r.attempt + 1,
            r.ticks,
            r.misses,
            r.miss_rate,
            r.max_consecutive,
            r.max_lag_us,
            r.wake_p99_us,
            r.turnaround_p99_us,
            r.sched_fifo,
            r.flood_sent,
            r.rx_frames,
            r.rx_unknown,
            r.rx_queue_overflow,
            r.sim_frames,
            r.sim_unknown,
            r.sim_rejected,
            r.cpu_s,
            r.wall_s,
            r.load_before,
            r.load_after,
            if r.safe_state { "  safe-state" } else { "" },
            if r.contended() {
                format!("  CONTENDED: {}", r.contenders.join(", "))
            } else {
                String::new()
            },
        );
    }
    println!(
        "columns: try = attempt of the pair; maxc = max consecutive misses; wake99/turn99 = wake \
         latency / turnaround p99, us; flood = frames the flooder sent; rx_all / rx_unk / rxov = \
         the bench's rx thread: frames taken off the bus / of those unknown IDs (counted, \
         dropped) / lost on a full rx queue; sim_fr / sim_uk / sim_rj = the sim thread: frames \
         taken from its rx queue / unknown IDs seen / frames refused; cpu_s = process CPU time; \
         load1 = 1-min load average before-after; safe-state = the watchdog's deadline policy \
         put the bench in its safe state; CONTENDED = another process had real-time threads"
    );

    let clean_pairs: Vec<(&Row, &Row)> = pairs
        .iter()
        .map(|&(i, j)| (&runs[i], &runs[j]))
        .filter(|(x, y)| !x.contended() && !y.contended())
        .map(|(x, y)| if x.flood { (y, x) } else { (x, y) })
        .collect();
    println!(
        "uncontended pairs (both runs without another process's real-time threads): {} of {}",
        clean_pairs.len(),
        pairs.len()
    );
    if !clean_pairs.is_empty() {
        let p: Vec<&Row> = clean_pairs.iter().map(|(p, _)| *p).collect();
        let f: Vec<&Row> = clean_pairs.iter().map(|(_, f)| *f).collect();
        compare("uncontended pairs", &p, &f);
    }
    let p: Vec<&Row> = runs.iter().filter(|r| !r.flood).collect();
    let f: Vec<&Row> = runs.iter().filter(|r| r.flood).collect();
    compare("every run (contended too)", &p, &f);

    let sum = |f: fn(&Row) -> u64, flood: bool| -> u64 {
        runs.iter().filter(|r| r.flood == flood).map(f).sum()
    };
    println!(
        "bus, flood runs: {} flood frames sent, {} counted and dropped as unknown IDs by the rx \
         thread, {} lost on a full rx queue; the sim thread took {} frames off its queue (plain \
         runs: {}), saw {} unknown IDs and refused {} frames",
        sum(|r| r.flood_sent, true),
        sum(|r| r.rx_unknown, true),
        sum(|r| r.rx_queue_overflow, true),
        sum(|r| r.sim_frames, true),
        sum(|r| r.sim_frames, false),
        sum(|r| r.sim_unknown, true),
        sum(|r| r.sim_rejected, true),
    );
    println!(
        "known frames at the rx thread (rx_all - rx_unk) vs frames the sim thread took: flood runs \
         {} vs {}, plain runs {} vs {}",
        sum(|r| r.rx_frames - r.rx_unknown, true),
        sum(|r| r.sim_frames, true),
        sum(|r| r.rx_frames - r.rx_unknown, false),
        sum(|r| r.sim_frames, false),
    );
    let cpu = |flood: bool| -> f64 {
        let v: Vec<f64> = runs
            .iter()
            .filter(|r| r.flood == flood)
            .map(|r| r.cpu_s / r.wall_s.max(1e-9))
            .collect();
        median(&v)
    };
    let loads: Vec<f64> = runs
        .iter()
        .flat_map(|r| [r.load_before, r.load_after])
        .collect();
    let (llo, lhi) = range(&loads);
    println!(
        "process CPU per wall second, median: plain {:.2}, flood {:.2}; 1-min load average over \
         the runs {llo:.2}..{lhi:.2} (median {:.2}) on {} CPUs",
        cpu(false),
        cpu(true),
        median(&loads),
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    Ok(())
}

/// Medians and ranges of the misses with and without the flood; for paired rows (same
/// length, pairwise neighbours in time) also the paired differences and their test.
fn compare(what: &str, plain: &[&Row], flooded: &[&Row]) {
    let m = |v: &[&Row]| -> Vec<f64> { v.iter().map(|r| r.misses as f64).collect() };
    let (pm, fm) = (m(plain), m(flooded));
    let ((plo, phi), (flo, fhi)) = (range(&pm), range(&fm));
    let (mp, mf) = (median(&pm), median(&fm));
    println!(
        "{what}: deadline misses, median plain {mp:.0} (n {}, range {plo:.0}..{phi:.0}), median \
         flood {mf:.0} (n {}, range {flo:.0}..{fhi:.0}), ratio of medians flood/plain {:.2}",
        pm.len(),
        fm.len(),
        mf / mp.max(1.0)
    );
    if what.contains("pairs") && pm.len() == fm.len() {
        let diffs: Vec<f64> = fm.iter().zip(&pm).map(|(f, p)| f - p).collect();
        let above = diffs.iter().filter(|&&d| d > 0.0).count();
        let nonzero = diffs.iter().filter(|&&d| d != 0.0).count();
        println!(
            "{what}: paired differences flood - plain {:?}, median {:+.0}; flood above plain in \
             {above} of {}; exact two-sided p: sign test {:.3}, Wilcoxon signed-rank {:.3}",
            diffs.iter().map(|d| *d as i64).collect::<Vec<_>>(),
            median(&diffs),
            diffs.len(),
            sign_test_p(above, nonzero),
            wilcoxon_p(&diffs)
        );
        let (hl, lo, hi) = hodges_lehmann(&diffs);
        println!(
            "{what}: flood effect on misses per run (Hodges-Lehmann): {hl:+.0}, 95 % CI \
             {lo:+.0} .. {hi:+.0} (of {} ticks a run)",
            plain.first().map_or(0, |r| r.ticks)
        );
        let ratios: Vec<f64> = fm
            .iter()
            .zip(&pm)
            .map(|(f, p)| ((f + 1.0) / (p + 1.0)).ln())
            .collect();
        let (hl, lo, hi) = hodges_lehmann(&ratios);
        println!(
            "{what}: flood/plain miss ratio (Hodges-Lehmann on log ratios): {:.2}, 95 % CI \
             {:.2} .. {:.2}",
            hl.exp(),
            lo.exp(),
            hi.exp()
        );
    }
}

#[cfg(test)]
mod tests;
