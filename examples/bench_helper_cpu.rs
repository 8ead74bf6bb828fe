//! How much CPU the bench's own threads take besides the sim thread: what is left on the
//! machine for a TCU beside it. Runs `dct_bench::realtime::run` (as `dct-bench run` does:
//! the built-in TCU on the in-process virtual bus, the bench's and the TCU's link threads,
//! the writer, the watchdog, the stall sampler) for the same wall time at each time scale
//! and prints every thread's share of one CPU from the run's timing.json `thread_cpu`
//! (schedstat of /proc/self/task/TID over the tick loop), each link's queue-to-bus latency
//! (summary.json `tx_latency`) and the TCU frames' wait from arrival to the tick that
//! applies them (`bus.rx_latency`). Prints figures; asserts nothing.
//!
//! cargo run --release --example bench_helper_cpu [-- [--wall-s S] [--scales 1,50]
//!     [--scenario PATH] [--rt] [--out DIR]]
//!
//! Defaults: 20 s of wall time per run, time scales 1 and 50, drive_60s, no real-time
//! privileges and a sleeping wait (the shares are CPU used, whatever the priority; a
//! spinning sim thread would only take a core from everyone else). `--rt` runs with the
//! scenario's own `[rt]` (SCHED_FIFO, pinned, sleep + spin), as `dct-bench run` does.
//! The socket link (SocketCAN) needs vcan: here both links run on the virtual bus, whose
//! rx side blocks in a channel as a socket read blocks with its timeout.

use anyhow::Context;
use dct_bench::{realtime, replay};
use dct_rt::{RtShared, ThreadCpuReport};
use dct_scenario::Scenario;
use std::collections::BTreeMap;
use std::path::PathBuf;

struct Args {
    wall_s: f64,
    scales: Vec<f64>,
    scenario: PathBuf,
    rt: bool,
    out: PathBuf,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut a = Args {
        wall_s: 20.0,
        scales: vec![1.0, 50.0],
        scenario: PathBuf::from("bench-configs/scenarios/drive_60s.toml"),
        rt: false,
        out: std::env::temp_dir().join(format!("bench-helper-cpu-{}", std::process::id())),
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = || it.next().with_context(|| format!("{arg} needs a value"));
        match arg.as_str() {
            "--wall-s" => a.wall_s = value()?.parse().context("--wall-s")?,
            "--scales" => {
                a.scales = value()?
                    .split(',')
                    .map(|s| s.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .context("--scales: numbers separated by commas")?
            }
            "--scenario" => a.scenario = value()?.into(),
            "--out" => a.out = value()?.into(),
            "--rt" => a.rt = true,
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    if !(a.wall_s.is_finite() && a.wall_s > 0.0)
        || a.scales.iter().any(|s| !(s.is_finite() && *s > 0.0))
    {
        anyhow::bail!("--wall-s and every --scales value must be positive");
    }
    Ok(a)
}

fn one_run(a: &Args, scenario: &Scenario, scale: f64) -> anyhow::Result<ThreadCpuReport> {
    let base = scenario
        .rt
        .clone()
        .unwrap_or_else(realtime::bench_rt_defaults);
    let opts = realtime::RealtimeOptions {
        out: a.out.join(format!("scale-{scale}")),
        duration_s: Some(a.wall_s / scale),
        time_scale: Some(scale),
        live_status: false,
        unprivileged: !a.rt,
        plots: false,
        ..realtime::RealtimeOptions::default()
    };
    let rt = realtime::rt_config_for(scenario, base, &opts);
    let tcu = realtime::builtin_tcu(scenario, opts.tcu_cycle_ms)?;
    let r = realtime::run(
        scenario,
        &rt,
        &opts,
        realtime::TcuPlacement::Virtual(tcu),
        replay::bench_frames_for,
        RtShared::new(),
    )?;
    println!(
        "time scale {scale}: {} ticks in {:.1} s wall, {} misses, max lag {:.0} us, run dir {}",
        r.timing.ticks,
        r.timing.wall_duration_s,
        r.timing.deadline_misses,
        r.timing.max_lag_us,
        r.dir.display()
    );
    print!("{}", r.timing.thread_cpu.table());
    let bus = &r.summary.bus;
    print_tx_latency("bench's link", bus.link.tx_latency);
    if let Some(tcu) = &bus.tcu {
        print_tx_latency("TCU's link", tcu.link.tx_latency);
    }
    match bus.rx_latency {
        Some(l) => println!(
            "TCU frames, arrival to the tick that applies them: p50 {:.1} us, p99 {:.1} us, \
             p99.9 {:.1} us, max {:.0} us",
            l.p50_us, l.p99_us, l.p999_us, l.max_us
        ),
        None => println!("no TCU frame applied"),
    }
    Ok(r.timing.thread_cpu)
}

/// A link's queue-to-bus latency (summary.json `bus.link.tx_latency`).
fn print_tx_latency(link: &str, latency: Option<dct_can::FrameLatency>) {
    match latency {
        Some(l) => println!(
            "{link}: {} frames, queue to bus p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.0} us",
            l.frames, l.p50_us, l.p99_us, l.p999_us, l.max_us
        ),
        None => println!("{link}: no frames sent"),
    }
}

/// Per thread name (threads of one name summed), the share in % at each scale.
fn side_by_side(scales: &[f64], reports: &[ThreadCpuReport]) {
    let mut by_name: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for (i, r) in reports.iter().enumerate() {
        for t in &r.threads {
            by_name
                .entry(&t.name)
                .or_insert_with(|| vec![0.0; reports.len()])[i] += t.share * 100.0;
        }
    }
    print!("\n{:<16}", "thread [% CPU]");
    for s in scales {
        print!(" {:>10}", format!("scale {s}"));
    }
    println!();
    for (name, shares) in &by_name {
        print!("{name:<16}");
        for v in shares {
            print!(" {v:>10.2}");
        }
        println!();
    }
    print!("{:<16}", "helpers (all)");
    for r in reports {
        print!(" {:>10.2}", r.helpers_share * 100.0);
    }
    println!();
}

fn main() -> anyhow::Result<()> {
    let a = parse_args()?;
    let scenario = Scenario::load(&a.scenario)?;
    println!(
        "{} s wall per run, {} ({})",
        a.wall_s,
        a.scenario.display(),
        if a.rt {
            "the scenario's [rt]: SCHED_FIFO, pinned"
        } else {
            "unprivileged, sleeping wait"
        }
    );
    let mut reports = Vec::new();
    for &scale in &a.scales {
        reports.push(one_run(&a, &scenario, scale)?);
    }
    side_by_side(&a.scales, &reports);
    Ok(())
}
