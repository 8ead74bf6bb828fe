//! The machine's floor for a spinning real-time loop, for `scripts/bench-timing`: a thread
//! with the executive's privileges (SCHED_FIFO, mlockall, pinned) that does nothing but
//! read CLOCK_MONOTONIC for a duration and records every gap between two reads of at least
//! one period. Such a gap is time the CPU was taken from the thread (an interrupt, a kernel
//! thread, RT throttling, the hypervisor descheduling the vCPU): no loop on this core,
//! however cheap its tick, can meet a deadline that falls in it. Prints one JSON object.
//!
//! cargo run --release -p dct-rt --example spin_floor -- --duration-s 30 --cpu 1

use clap::Parser;
use dct_rt::sched::apply_to_current_thread;
use dct_rt::{Clock, MonotonicClock, RtConfig};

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
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    anyhow::ensure!(
        a.duration_s.is_finite() && a.duration_s > 0.0,
        "--duration-s must be positive"
    );
    anyhow::ensure!(
        a.interval_us.is_finite() && a.interval_us > 0.0,
        "--interval-us must be positive"
    );
    let cfg = RtConfig {
        sched_fifo_priority: a.priority,
        mlockall: true,
        pin_cpu: true,
        cpu: a.cpu,
        ..RtConfig::default()
    };
    let (grants, floor) = std::thread::spawn(move || {
        let grants = apply_to_current_thread(&cfg);
        (grants, spin(a.duration_s, a.interval_us))
    })
    .join()
    .map_err(|_| anyhow::anyhow!("the spin thread panicked"))?;
    let out = serde_json::json!({
        "duration_s": a.duration_s,
        "interval_us": a.interval_us,
        "periods": (a.duration_s * 1e6 / a.interval_us).floor(),
        "gaps_ge_interval": floor.gaps,
        "gaps_ge_1ms": floor.gaps_1ms,
        "gaps_ge_10ms": floor.gaps_10ms,
        "lost_periods": floor.lost_periods,
        "max_gap_us": floor.max_gap_ns as f64 / 1e3,
        "sched_fifo": grants.sched_fifo.granted,
        "mlockall": grants.mlockall.granted,
        "cpu": grants.cpu,
    });
    println!("{out}");
    Ok(())
}

#[derive(Default)]
struct Floor {
    gaps: u64,
    gaps_1ms: u64,
    gaps_10ms: u64,
    /// Whole periods inside the gaps: the deadlines a zero-cost loop would have missed.
    lost_periods: u64,
    max_gap_ns: u64,
}

fn spin(duration_s: f64, interval_us: f64) -> Floor {
    let clock = MonotonicClock::new();
    let interval_ns = (interval_us * 1e3) as u64;
    let end = clock.now_ns() + (duration_s * 1e9) as u64;
    let mut f = Floor::default();
    let mut prev = clock.now_ns();
    while prev < end {
        let now = clock.now_ns();
        let gap = now.saturating_sub(prev);
        prev = now;
        if gap >= interval_ns {
            f.gaps += 1;
            f.lost_periods += gap / interval_ns;
            f.gaps_1ms += u64::from(gap >= 1_000_000);
            f.gaps_10ms += u64::from(gap >= 10_000_000);
        }
        f.max_gap_ns = f.max_gap_ns.max(gap);
    }
    f
}
