//! Long lockstep runs in bounded memory (docs/design.md, "Streaming runs"), printed, never
//! asserted: the WLTC class 3 drive cycle (bench-configs/scenarios/drive_cycle_wltc3.toml) in
//! lockstep, with its series streamed to disk (series.csv, driver.csv, the plots and the
//! scalograms, as `dct-bench sim` writes them) and without series (a campaign case), each in a
//! fresh process: peak RSS (VmHWM), wall and CPU time, the size of series.csv.
//! Goal: peak RSS <= 300 MB with series, the same for a short and the full-length run.
//!
//! cargo run --release --example bench_drive_cycle [-- --durations 60,1800] [--series-every N]
//!
//! `--series-every` (default 10: 1 kHz, about 0.8 GB of series.csv for 1800 s; 1 writes every
//! tick, about 8 GB) thins only the file: the memory does not depend on it.

use dct_bench::lockstep::{self, NoSeries};
use dct_bench::memory::{peak_rss_mb, process_cpu_s as cpu_s};
use dct_bench::streaming::StreamingRecorder;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// The measured run, in this (child) process; prints one `result` line.
fn child(duration_s: f64, series_every: Option<usize>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("bench-configs/scenarios/drive_cycle_wltc3.toml");
    let mut scenario = dct_scenario::Scenario::load(&path).expect("the drive cycle loads");
    scenario.duration_s = duration_s;
    let dir = std::env::temp_dir().join(format!("dct-bench-drive-cycle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (c0, t0) = (cpu_s(), Instant::now());
    let summary = match series_every {
        Some(every) => {
            let mut rec = StreamingRecorder::create(&dir, &scenario, Some(every)).expect("files");
            let s = lockstep::run_driveline_into(&scenario, &mut rec, &mut |_| {}).expect("runs");
            rec.finish(&scenario, &s).expect("series and plots");
            s
        }
        None => lockstep::run_driveline_into(&scenario, &mut NoSeries, &mut |_| {}).expect("runs"),
    };
    let (wall, cpu) = (t0.elapsed().as_secs_f64(), cpu_s() - c0);
    let series_mb = std::fs::metadata(dir.join("series.csv")).map_or(0.0, |m| m.len() as f64 / 1e6);
    let _ = std::fs::remove_dir_all(&dir);
    println!(
        "result peak_rss_mb {:.1} wall_s {wall:.1} cpu_s {cpu:.1} series_mb {series_mb:.0} shifts {}",
        peak_rss_mb(),
        summary.shifts.len()
    );
}

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let every: usize = arg(&args, "--series-every")
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    if let Some(d) = arg(&args, "--child").and_then(|v| v.parse().ok()) {
        child(d, arg(&args, "--series").and_then(|v| v.parse().ok()));
        return;
    }
    let durations: Vec<f64> = arg(&args, "--durations")
        .unwrap_or("60,1800")
        .split(',')
        .filter_map(|v| v.parse().ok())
        .collect();
    let exe = std::env::current_exe().expect("own path");
    println!("load average before: {}", load());
    for d in durations {
        for series in [Some(every), None] {
            let mut cmd = Command::new(&exe);
            cmd.args(["--child", &d.to_string()]);
            if let Some(e) = series {
                cmd.args(["--series", &e.to_string()]);
            }
            let out = cmd.output().expect("child runs");
            let text = String::from_utf8_lossy(&out.stdout);
            let line = text
                .lines()
                .find_map(|l| l.strip_prefix("result "))
                .unwrap_or("no result (the child failed)");
            let what = match series {
                Some(e) => format!("series every {e} tick(s) + plots"),
                None => "no series".to_string(),
            };
            println!("drive cycle {d:>6.0} s, {what:<32}: {line}");
            if !out.status.success() {
                eprintln!("{}", String::from_utf8_lossy(&out.stderr));
            }
        }
    }
    println!("goal: peak RSS <= 300 MB with series, independent of the duration");
    println!("load average after: {}", load());
}
