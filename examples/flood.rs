//! Issue 4, "what it must show" 3: a flood of 10,000 frames/s of unknown IDs on the bus does
//! not change the simulation thread's miss count. Runs the bench's real-time loop
//! (`dct_bench::realtime::run`, as `dct-bench run` does, built-in TCU on the virtual bus)
//! twice for the same simulated time: once plain, once with the flood, and prints both
//! runs' deadline misses, miss rates and unknown-ID counts side by side. Prints figures;
//! asserts nothing (timing on a shared machine is noise, see README).
//!
//! The flood is sent from the TCU's node of the virtual bus (the only node `realtime::run`
//! hands out), by a thread of its own beside the TCU's link: every flood frame reaches the
//! bench's rx thread, which counts it and keeps it off the sim thread's queue.
//!
//! cargo run --release --example flood [-- [SECONDS] [--pairs N] [--rate HZ] [--scenario PATH] [--unprivileged] [--out DIR]]
//!
//! Defaults: 20 s per run, 10,000 frames/s, bench-configs/scenarios/drive_60s.toml with its
//! own `[rt]` settings (SCHED_FIFO, pinned, spinning: as `dct-bench run`); `--unprivileged`
//! runs without real-time privileges and with a sleeping wait; `--pairs N` repeats the
//! comparison, every second pair with the flood first.

use anyhow::Context;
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
    /// Pairs of runs; odd pairs run the flood first, so that an order effect shows.
    pairs: usize,
}

fn parse_args() -> anyhow::Result<Args> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut a = Args {
        seconds: 20.0,
        rate_hz: 10_000.0,
        scenario: root.join("bench-configs/scenarios/drive_60s.toml"),
        unprivileged: false,
        out: root.join("target/flood-example"),
        pairs: 1,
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

/// A line of the table: its name and how to print it from a run.
type Column = (&'static str, fn(&Row) -> String);

/// The figures of one run.
struct Row {
    ticks: u64,
    misses: u64,
    miss_rate: f64,
    max_consecutive: u64,
    max_lag_us: f64,
    turnaround_p99_us: f64,
    turnaround_max_us: f64,
    flood_sent: u64,
    bench_rx_unknown: u64,
    bench_rx_frames: u64,
    rx_queue_overflow: u64,
    safe_state: bool,
}

fn one_run(a: &Args, scenario: &Scenario, flood: bool, n: usize) -> anyhow::Result<Row> {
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
    let node: realtime::TcuNode = Box::new(move |bus, time_scale, stop| {
        let flooder = if flood {
            let cfg = FloodConfig {
                rate_hz,
                duration: None,
                ..FloodConfig::default()
            };
            Some(spawn_flood_on(bus.clone(), cfg).context("cannot start the flood")?)
        } else {
            None
        };
        let report = tcu(bus, time_scale, stop);
        if let Some(f) = flooder {
            sent_in.store(f.stop(), Ordering::Relaxed);
        }
        report
    });
    let r = realtime::run(
        scenario,
        &rt,
        &opts,
        realtime::TcuPlacement::Virtual(node),
        replay::bench_frames_for,
        RtShared::new(),
    )?;
    let t = &r.timing;
    let link = &r.summary.bus.link.counts;
    Ok(Row {
        ticks: t.ticks,
        misses: t.deadline_misses,
        miss_rate: t.miss_rate,
        max_consecutive: t.max_consecutive_misses,
        max_lag_us: t.max_lag_us,
        turnaround_p99_us: t.turnaround_us.p99,
        turnaround_max_us: t.turnaround_us.max,
        flood_sent: sent.load(Ordering::Relaxed),
        bench_rx_unknown: link.rx_unknown_id,
        bench_rx_frames: link.rx_frames,
        rx_queue_overflow: link.rx_queue_overflow,
        safe_state: r.summary.watchdog.safe_state_tick.is_some(),
    })
}

fn main() -> anyhow::Result<()> {
    let a = parse_args()?;
    let scenario = Scenario::load(&a.scenario)?;
    eprintln!(
        "{}: 2 x {} s simulated, flood {} frames/s{}; run dirs under {}",
        scenario.name,
        a.seconds,
        a.rate_hz,
        if a.unprivileged { ", unprivileged" } else { "" },
        a.out.display()
    );
    let mut runs: Vec<(String, Row)> = Vec::new();
    for pair in 0..a.pairs {
        let order = if pair % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        for flood in order {
            let name = format!("{} {}", if flood { "flood" } else { "plain" }, pair + 1);
            runs.push((name, one_run(&a, &scenario, flood, pair + 1)?));
        }
    }
    let rows: [Column; 12] = [
        ("ticks", |r| r.ticks.to_string()),
        ("deadline misses", |r| r.misses.to_string()),
        ("miss rate", |r| format!("{:.2e}", r.miss_rate)),
        ("max consecutive misses", |r| r.max_consecutive.to_string()),
        ("max lag, us", |r| format!("{:.1}", r.max_lag_us)),
        ("turnaround p99, us", |r| {
            format!("{:.1}", r.turnaround_p99_us)
        }),
        ("turnaround max, us", |r| {
            format!("{:.1}", r.turnaround_max_us)
        }),
        ("flood frames sent", |r| r.flood_sent.to_string()),
        ("bench rx unknown-ID frames", |r| {
            r.bench_rx_unknown.to_string()
        }),
        ("bench rx frames (all)", |r| r.bench_rx_frames.to_string()),
        ("bench rx queue overflow", |r| {
            r.rx_queue_overflow.to_string()
        }),
        ("safe state entered", |r| r.safe_state.to_string()),
    ];
    print!("{:<28}", "");
    for (name, _) in &runs {
        print!(" {name:>12}");
    }
    println!();
    for (name, f) in &rows {
        print!("{name:<28}");
        for (_, r) in &runs {
            print!(" {:>12}", f(r));
        }
        println!();
    }
    let total = |flood: bool| -> u64 {
        runs.iter()
            .filter(|(n, _)| n.starts_with("flood") == flood)
            .map(|(_, r)| r.misses)
            .sum()
    };
    let (plain, flooded) = (total(false), total(true));
    println!(
        "deadline misses over {} pair(s): plain {plain}, flood {flooded} ({:+})",
        a.pairs,
        flooded as i64 - plain as i64
    );
    Ok(())
}
