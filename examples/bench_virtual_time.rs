//! Speed of a virtual-time run: the 10 s run-up with the built-in TCU in process, stepped by
//! the step protocol over the in-process virtual bus (docs/bus.md, "Virtual time"), plots
//! off, series every 10th tick. Prints the wall time, steps/s, the real-time factor and the
//! share of wall time in the plant, on the bus and waiting for the TCU (median of RUNS runs),
//! for the default `[rt] virtual_poll_us` and, interleaved in the same run, for 0 (both
//! sides block at once). Asserts nothing (see README). Goal: >= 5x real time (10 s
//! simulated in <= 2 s).
//!
//! cargo run --release --example bench_virtual_time [-- RUNS]

use dct_bench::realtime::{self, RealtimeOptions};
use dct_bench::virtual_time::{self as vt, StepReport, VirtualOptions, VirtualTcu};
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
    let default_poll_us = dct_rt::RtConfig::default().virtual_poll_us;
    let mut rows: [Vec<StepReport>; 2] = [Vec::new(), Vec::new()];
    for i in 0..runs.max(1) {
        for (which, poll_us) in [default_poll_us, 0].into_iter().enumerate() {
            let s = one_run(&scenario, &tmp.join(format!("run{i}-{poll_us}")), poll_us)?;
            println!(
                "run {i}, virtual_poll_us = {poll_us}:{}",
                s.line().trim_start_matches(' ')
            );
            rows[which].push(s);
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let polled = median(&mut rows[0]);
    let blocking = median(&mut rows[1]);
    print_median(&polled, &format!("virtual_poll_us = {default_poll_us}"));
    print_median(&blocking, "virtual_poll_us = 0");
    println!(
        "polling / blocking: {:.2}x the speed (medians of the same interleaved run)",
        blocking.wall_s / polled.wall_s.max(1e-9)
    );
    Ok(())
}

fn one_run(scenario: &Scenario, out: &Path, poll_us: u32) -> anyhow::Result<StepReport> {
    let opts = VirtualOptions {
        base: RealtimeOptions {
            out: out.to_path_buf(),
            live_status: false,
            unprivileged: true,
            plots: false,
            ..RealtimeOptions::default()
        },
        step_timeout: vt::DEFAULT_STEP_TIMEOUT,
    };
    let mut rt = realtime::rt_config_for(scenario, realtime::bench_rt_defaults(), &opts.base);
    rt.virtual_poll_us = poll_us;
    let tcu = realtime::builtin_can_tcu(scenario, 1.0, None)?;
    let peer = VirtualTcu::InProcess(vt::builtin_peer(
        tcu,
        Duration::from_secs(30),
        rt.virtual_poll(),
    ));
    let r = vt::run(
        scenario,
        &rt,
        &opts,
        peer,
        dct_bench::replay::bench_frames_for,
        dct_rt::RtShared::new(),
    )?;
    if let Some(e) = r.error {
        anyhow::bail!("{}: {e}", out.display());
    }
    Ok(r.summary.step.unwrap_or_default())
}

fn median(rows: &mut [StepReport]) -> StepReport {
    rows.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
    rows[rows.len() / 2].clone()
}

fn print_median(m: &StepReport, what: &str) {
    let pct = |x: f64| 100.0 * x / m.wall_s.max(1e-9);
    println!(
        "{what}: median {:.1} s simulated in {:.3} s wall = {:.1}x real time (goal >= 5x), {:.0} steps/s; \
         plant {:.0} %, bus {:.0} %, waiting for the TCU {:.0} %, rest (journal, log) {:.0} %",
        m.simulated_s,
        m.wall_s,
        m.realtime_factor,
        m.steps_per_s,
        pct(m.plant_s),
        pct(m.bus_s),
        pct(m.tcu_wait_s),
        (100.0 - pct(m.plant_s) - pct(m.bus_s) - pct(m.tcu_wait_s)).max(0.0)
    );
}
