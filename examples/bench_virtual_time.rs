//! Speed of a virtual-time run: the 10 s run-up with the built-in TCU in process, stepped by
//! the step protocol over the in-process virtual bus (docs/bus.md, "Virtual time"), plots
//! off, series every 10th tick. Prints the wall time, steps/s, the real-time factor and the
//! share of wall time in the plant, on the bus and waiting for the TCU (median of RUNS runs).
//! Asserts nothing (see README). Goal: >= 5x real time (10 s simulated in <= 2 s).
//!
//! cargo run --release --example bench_virtual_time [-- RUNS]

use dct_bench::realtime::{self, RealtimeOptions};
use dct_bench::virtual_time::{self as vt, VirtualOptions, VirtualTcu};
use dct_scenario::Scenario;
use std::path::Path;
use std::time::Duration;

fn main() -> anyhow::Result<()> {
    let runs: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(3);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml");
    let scenario = Scenario::load(&path)?;
    let tmp = std::env::temp_dir().join(format!("dct-bench-vt-{}", std::process::id()));
    let mut rows = Vec::new();
    for i in 0..runs.max(1) {
        let opts = VirtualOptions {
            base: RealtimeOptions {
                out: tmp.join(format!("run{i}")),
                live_status: false,
                unprivileged: true,
                plots: false,
                ..RealtimeOptions::default()
            },
            step_timeout: vt::DEFAULT_STEP_TIMEOUT,
        };
        let rt = realtime::rt_config_for(&scenario, realtime::bench_rt_defaults(), &opts.base);
        let tcu = realtime::builtin_can_tcu(&scenario, 1.0, None)?;
        let peer = VirtualTcu::InProcess(vt::builtin_peer(tcu, Duration::from_secs(30)));
        let r = vt::run(
            &scenario,
            &rt,
            &opts,
            peer,
            dct_bench::replay::bench_frames_for,
            dct_rt::RtShared::new(),
        )?;
        if let Some(e) = r.error {
            anyhow::bail!("run {i}: {e}");
        }
        let s = r.summary.step.unwrap_or_default();
        println!("run {i}:{}", s.line().trim_start_matches(' '));
        rows.push(s);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    rows.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
    let m = &rows[rows.len() / 2];
    let pct = |x: f64| 100.0 * x / m.wall_s.max(1e-9);
    println!(
        "median of {}: {:.1} s simulated in {:.3} s wall = {:.1}x real time (goal >= 5x), {:.0} steps/s; \
         plant {:.0} %, bus {:.0} %, waiting for the TCU {:.0} %, rest (journal, log) {:.0} %",
        rows.len(),
        m.simulated_s,
        m.wall_s,
        m.realtime_factor,
        m.steps_per_s,
        pct(m.plant_s),
        pct(m.bus_s),
        pct(m.tcu_wait_s),
        (100.0 - pct(m.plant_s) - pct(m.bus_s) - pct(m.tcu_wait_s)).max(0.0)
    );
    Ok(())
}
