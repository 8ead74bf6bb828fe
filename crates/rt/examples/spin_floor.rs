//! The machine's floor for a spinning real-time loop, for `scripts/bench-timing`: a thread
//! with the executive's privileges (SCHED_FIFO, mlockall, pinned) that does nothing but
//! read CLOCK_MONOTONIC for a duration and records every gap between two reads of at least
//! one period ([`dct_rt::doctor::probe::spin_floor`], what `dct-bench doctor` measures too).
//! Such a gap is time the CPU was taken from the thread (an interrupt, a kernel thread, RT
//! throttling, the hypervisor descheduling the vCPU): no loop on this core, however cheap
//! its tick, can meet a deadline that falls in it. Prints one JSON object.
//!
//! cargo run --release -p dct-rt --example spin_floor -- --duration-s 30 --cpu 1

use clap::Parser;
use dct_rt::doctor::probe::spin_floor;
use dct_rt::idle_poll::IdlePoll;
use dct_rt::RtConfig;

#[derive(Parser, Debug)]
struct Args {
    /// Spin for this long, s.
    #[arg(long, default_value_t = 30.0)]
    duration_s: f64,
    /// The period whose loss counts, us.
    #[arg(long, default_value_t = 100.0)]
    interval_us: f64,
    /// SCHED_FIFO priority (0 = none).
    #[arg(long, default_value_t = 80)]
    priority: u8,
    /// CPU to pin to (default: the last allowed CPU).
    #[arg(long)]
    cpu: Option<usize>,
    /// Hold the 0 us PM QoS request on /dev/cpu_dma_latency meanwhile (root), as `dct-bench
    /// run` does by default: every idle CPU polls. On a VM whose host caps its CPU time the
    /// polling vCPUs count as busy, and the floor then shows what that costs this CPU.
    #[arg(long)]
    idle_poll: bool,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    anyhow::ensure!(
        a.duration_s.is_finite() && a.duration_s > 0.0,
        "--duration-s must be positive"
    );
    anyhow::ensure!(
        a.interval_us.is_finite() && a.interval_us > 0.0 && a.interval_us <= 1e6,
        "--interval-us must be within (0, 1e6]"
    );
    let cfg = RtConfig {
        rate_hz: (1e6 / a.interval_us).round().max(1.0) as u32,
        sched_fifo_priority: a.priority,
        mlockall: true,
        pin_cpu: true,
        cpu: a.cpu,
        idle_poll: if a.idle_poll {
            IdlePoll::All
        } else {
            IdlePoll::Off
        },
        ..RtConfig::default()
    };
    // The request a run with this cfg holds: none unless --idle-poll.
    let (grant, _hold) = dct_rt::idle_poll::hold_for(&cfg, cfg.cpu, &dct_rt::SysRoot::system());
    anyhow::ensure!(
        !a.idle_poll || grant.granted,
        "--idle-poll: {}",
        grant.detail
    );
    // The interval is the period of the rate (whole Hz), as the executive's.
    let f = spin_floor(&cfg, a.duration_s)?;
    let mut out = serde_json::to_value(&f)?;
    out["idle_poll"] = a.idle_poll.into();
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}
