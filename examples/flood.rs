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

/// SCHED_FIFO / SCHED_RR threads of other user-space processes, as "comm[pid] FIFO prio".
/// Kernel threads (empty cmdline: migration, irq threads) are the machine's and left out.
fn foreign_rt_threads() -> Vec<String> {
    let me = std::process::id().to_string();
    let mut found = Vec::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return found;
    };
    for p in procs.flatten() {
        let pid = p.file_name().to_string_lossy().into_owned();
        if pid == me || !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let user_space = std::fs::read(p.path().join("cmdline")).is_ok_and(|c| !c.is_empty());
        if !user_space {
            continue;
        }
        let Ok(tasks) = std::fs::read_dir(p.path().join("task")) else {
            continue;
        };
        for t in tasks.flatten() {
            let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
                continue;
            };
            let Some((head, rest)) = stat.rsplit_once(')') else {
                continue;
            };
            let comm = head.split_once('(').map_or("?", |(_, c)| c);
            // After ')': field 3 (state) is index 0; rt_priority is field 40, policy 41.
            let f: Vec<&str> = rest.split_whitespace().collect();
            let policy = match f.get(38).and_then(|v| v.parse::<u32>().ok()) {
                Some(1) => "FIFO",
                Some(2) => "RR",
                _ => continue,
            };
            let prio = f.get(37).copied().unwrap_or("?");
            let entry = format!("{comm}[{pid}] {policy} {prio}");
            if !found.contains(&entry) {
                found.push(entry);
            }
        }
    }
    found
}

/// Samples [`foreign_rt_threads`] every 100 ms until stopped; gives back all it saw.
struct Sampler {
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<Vec<String>>,
}

impl Sampler {
    fn start() -> std::io::Result<Self> {
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop_in = stop.clone();
        let thread = std::thread::Builder::new()
            .name("rt-sampler".into())
            .spawn(move || {
                let mut seen: Vec<String> = Vec::new();
                loop {
                    for e in foreign_rt_threads() {
                        // The same thread seen again: keep one entry per process and policy.
                        if !seen.contains(&e) {
                            seen.push(e);
                        }
                    }
                    if stop_in.load(Ordering::Relaxed) {
                        return seen;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
            })?;
        Ok(Self { stop, thread })
    }

    fn stop(self) -> Vec<String> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// Waits up to `max_s` for no other process to have real-time threads; the last ones seen.
fn wait_for_quiet(max_s: f64) -> Vec<String> {
    let t0 = std::time::Instant::now();
    loop {
        let now = foreign_rt_threads();
        if now.is_empty() || t0.elapsed().as_secs_f64() >= max_s {
            return now;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
}

/// The 1-minute load average.
fn loadavg() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

/// User + system CPU time of this process, s (/proc/self/stat, clock ticks of 1/100 s: the
/// USER_HZ of every Linux ABI in use).
fn process_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line, 12 and 13 after ')'.
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    match (tick(11), tick(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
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

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// Exact two-sided Wilcoxon signed-rank test of "the paired differences are centred on 0"
/// (zeros dropped, ties given their mean rank): the share of the 2^n sign patterns whose
/// rank sum of positive differences lies at least as far from its mean as the observed one.
fn wilcoxon_p(diffs: &[f64]) -> f64 {
    let d: Vec<f64> = diffs
        .iter()
        .copied()
        .filter(|d| *d != 0.0)
        .take(20)
        .collect();
    let n = d.len();
    if n == 0 {
        return 1.0;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| d[i].abs().total_cmp(&d[j].abs()));
    let mut rank = vec![0.0; n];
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && d[order[j + 1]].abs() == d[order[i]].abs() {
            j += 1;
        }
        for k in i..=j {
            rank[order[k]] = (i + j) as f64 / 2.0 + 1.0;
        }
        i = j + 1;
    }
    let mean = rank.iter().sum::<f64>() / 2.0;
    let w = |mask: u32| -> f64 {
        (0..n)
            .filter(|k| mask & (1 << k) != 0)
            .map(|k| rank[k])
            .sum()
    };
    let observed = (0..n)
        .filter(|&k| d[k] > 0.0)
        .fold(0u32, |m, k| m | (1 << k));
    let dev = (w(observed) - mean).abs();
    let total = 1u32 << n;
    let hits = (0..total)
        .filter(|&m| (w(m) - mean).abs() >= dev - 1e-9)
        .count();
    hits as f64 / f64::from(total)
}

/// Hodges-Lehmann estimate of the centre of `d` (the median of the Walsh averages) and its
/// exact 95 % confidence interval from the Wilcoxon signed-rank distribution (no ties).
fn hodges_lehmann(d: &[f64]) -> (f64, f64, f64) {
    let n = d.len();
    let mut walsh = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        for j in i..n {
            walsh.push((d[i] + d[j]) / 2.0);
        }
    }
    walsh.sort_by(f64::total_cmp);
    let centre = median(&walsh);
    // Null distribution of W+ over ranks 1..n: counts[w] = subsets of {1..n} summing to w.
    let max_w = n * (n + 1) / 2;
    let mut counts = vec![0f64; max_w + 1];
    counts[0] = 1.0;
    for r in 1..=n {
        for w in (r..=max_w).rev() {
            counts[w] += counts[w - r];
        }
    }
    let total = 2f64.powi(n as i32);
    // Largest c with P(W+ <= c) <= 2.5 %: the interval is walsh[c] ..= walsh[N - 1 - c].
    let mut cum = 0.0;
    let mut c = None;
    for (w, k) in counts.iter().enumerate() {
        cum += k;
        if cum / total <= 0.025 {
            c = Some(w);
        } else {
            break;
        }
    }
    match c {
        Some(c) if c < walsh.len() / 2 => (centre, walsh[c], walsh[walsh.len() - 1 - c]),
        _ => (centre, f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// Exact two-sided sign test: P(at least this lopsided a split of n fair coin flips).
fn sign_test_p(above: usize, n: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let k = above.min(n - above);
    let choose = |n: usize, k: usize| -> f64 {
        (0..k).fold(1.0, |c, i| c * (n - i) as f64 / (i + 1) as f64)
    };
    let tail: f64 = (0..=k).map(|i| choose(n, i)).sum::<f64>() / 2f64.powi(n as i32);
    (2.0 * tail).min(1.0)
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

fn range(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo, hi)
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
mod tests {
    use super::*;

    #[test]
    fn exact_tests_match_hand_counts() {
        // n = 5, all positive: only the all-positive and all-negative patterns are as far out.
        assert!((wilcoxon_p(&[169.0, 87.0, 104.0, 12.0, 1021.0]) - 2.0 / 32.0).abs() < 1e-12);
        // Ranks 1..5, the rank-2 one negative: W+ = 13, |W - 7.5| >= 5.5 for W in
        // {0, 1, 2, 13, 14, 15}: 6 of 32 patterns.
        assert!((wilcoxon_p(&[1.0, -2.0, 3.0, 4.0, 5.0]) - 6.0 / 32.0).abs() < 1e-12);
        assert!((sign_test_p(4, 5) - 12.0 / 32.0).abs() < 1e-12);
        assert!((sign_test_p(5, 5) - 2.0 / 32.0).abs() < 1e-12);
        assert_eq!(sign_test_p(3, 6), 1.0);
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
        // n = 12: the exact two-sided 5 % critical value of W+ is 13, so the interval runs
        // from the 14th to the 65th of the 78 Walsh averages.
        let d: Vec<f64> = (1..=12).map(f64::from).collect();
        let mut walsh: Vec<f64> = Vec::new();
        for i in 0..12 {
            for j in i..12 {
                walsh.push((d[i] + d[j]) / 2.0);
            }
        }
        walsh.sort_by(f64::total_cmp);
        let (centre, lo, hi) = hodges_lehmann(&d);
        assert_eq!((centre, lo, hi), (6.5, walsh[13], walsh[64]));
        // Too few pairs for a 95 % interval: unbounded.
        assert_eq!(
            hodges_lehmann(&[1.0, 2.0, 3.0, 4.0, 5.0]).1,
            f64::NEG_INFINITY
        );
    }
}
