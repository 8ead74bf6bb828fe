//! Campaign performance figures (docs/campaigns.md, *Performance*), printed, never asserted:
//! - parallel efficiency: cases/s of the paper's crossing x pre-selection campaign with 2
//!   workers against 1 worker, in one run (goal: >= 1.8x, efficiency >= 0.9);
//! - one run-up (a) case, 10 s, no series, one core: CPU and wall time (goal: <= 0.5 s);
//! - CPU time per case at 1 and 2 workers (the same work: a rise says the cores contend);
//! - peak memory of the process running 2 workers with no series (goal: <= 100 MB a worker);
//! - the 200-case campaign's wall time, estimated from the 2-worker rate, or measured with
//!   `--full` (goal: <= 2 min).
//!
//! The machine is shared: the load average before and after, and the CPU share the workers
//! got (CPU time / (wall x workers)), say how contended each figure was.
//!
//! cargo run --release --example bench_campaign [-- --cases N] [--full]

use dct_bench::campaign::{resolve, run, spec};
use dct_bench::memory::{peak_rss_mb, process_cpu_s as cpu_s};
use std::path::Path;
use std::time::Instant;

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// Runs `cases` on `jobs` workers; (cases/s, CPU share of the workers, CPU seconds).
fn rate(cases: &[&resolve::ResolvedCase], hash: &str, jobs: usize) -> (f64, f64, f64) {
    let out =
        std::env::temp_dir().join(format!("dct-bench-campaign-{}-{jobs}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(out.join("cases")).expect("temp dir");
    let opts = run::RunOptions {
        out: out.clone(),
        jobs,
        keep_runs: false,
        quiet: true,
    };
    let (c0, t0) = (cpu_s(), Instant::now());
    run::run_all(cases, hash, &opts).expect("cases run");
    let wall = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&out);
    let cpu = cpu_s() - c0;
    (cases.len() as f64 / wall, cpu / (wall * jobs as f64), cpu)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .iter()
        .position(|a| a == "--cases")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let full = args.iter().any(|a| a == "--full");
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench-configs/campaigns/paper_crossing_preselect.toml");
    let file = spec::CampaignFile::load(&path).expect("campaign loads");
    let c = resolve::resolve(&path, file).unwrap_or_else(|e| panic!("{e:?}"));
    let hash = c.record.hash.clone();
    let cases: Vec<&resolve::ResolvedCase> = c.cases.iter().take(n).collect();
    println!("load average before: {}", load());

    // One run-up (a) of 10 s with no series, on one core: the median of 3.
    let runup = dct_scenario::Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml"),
    )
    .expect("runup_a");
    let mut runs: Vec<(f64, f64)> = (0..3)
        .map(|_| {
            let (c, t) = (cpu_s(), Instant::now());
            dct_bench::lockstep::run_driveline(&runup, false, &mut |_| {}).expect("runs");
            (cpu_s() - c, t.elapsed().as_secs_f64())
        })
        .collect();
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!(
        "run-up (a) 10 s, no series, 1 core: median {:.2} s CPU, {:.2} s wall (CPU of the 3 runs {:.2} {:.2} {:.2}; goal <= 0.5 s)",
        runs[1].0, runs[1].1, runs[0].0, runs[1].0, runs[2].0
    );
    println!("  peak RSS so far: {:.1} MB", peak_rss_mb());

    let (r1, share1, cpu1) = rate(&cases, &hash, 1);
    let rss1 = peak_rss_mb();
    let (r2, share2, cpu2) = rate(&cases, &hash, 2);
    let rss2 = peak_rss_mb();
    println!("{n} cases of {} (10 s run-ups, no series):", c.record.name);
    println!(
        "  1 worker : {r1:.3} cases/s, {:.2} s CPU per case (CPU share {share1:.2}), peak RSS {rss1:.1} MB",
        cpu1 / n as f64
    );
    println!(
        "  2 workers: {r2:.3} cases/s, {:.2} s CPU per case (CPU share {share2:.2}), peak RSS {rss2:.1} MB",
        cpu2 / n as f64
    );
    println!(
        "  speed-up {:.2}x, parallel efficiency {:.2} (goal >= 1.8x, >= 0.9)",
        r2 / r1,
        r2 / r1 / 2.0
    );
    println!(
        "  memory per worker: at most {:.1} MB (peak RSS with 2 workers / 2; goal <= 100 MB)",
        rss2 / 2.0
    );
    if full {
        let all: Vec<&resolve::ResolvedCase> = c.cases.iter().collect();
        let t = Instant::now();
        let (_, share, _) = rate(&all, &hash, 2);
        println!(
            "  all {} cases on 2 workers: {:.1} s wall, CPU share {share:.2} (goal <= 120 s)",
            all.len(),
            t.elapsed().as_secs_f64()
        );
    } else {
        println!("  all {} cases on 2 workers, estimated from that rate: {:.1} s (goal <= 120 s; --full measures it)", c.cases.len(), c.cases.len() as f64 / r2);
    }
    println!("load average after: {}", load());
}
