//! The bench loop with a synthetic workload, for `scripts/bench-timing`: runs the real
//! executive (SCHED_FIFO, mlockall, pinned, sleep-then-spin) for a duration and writes
//! `timing.json` and `timing.txt` into `--out`.
//!
//! The workload integrates a small stiff ODE (a 2-mass torsional spring, RK4) for a
//! calibrated number of steps per tick, so its cost is real arithmetic, not a timed spin.
//!
//! cargo run --release -p dct-rt --example bench_loop -- --duration-s 20 --out /tmp/b

use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use dct_rt::{run, Clock, MonotonicClock, RtConfig, RtShared, TickContext, TickOutcome, TickTask};

#[derive(Parser, Debug)]
struct Args {
    /// Run for this long, s of simulated time.
    #[arg(long, default_value_t = 30.0)]
    duration_s: f64,
    /// Tick rate, Hz.
    #[arg(long, default_value_t = 10_000)]
    rate_hz: u32,
    /// Work per tick, us (calibrated at start).
    #[arg(long, default_value_t = 5.0)]
    cost_us: f64,
    /// Sleep until this long before each release, then spin, us (the period = pure spin);
    /// default: half the period.
    #[arg(long)]
    spin_margin_us: Option<f64>,
    /// SCHED_FIFO priority (0 = none).
    #[arg(long, default_value_t = 80)]
    priority: u8,
    /// CPU to pin the loop to (default: the last allowed CPU).
    #[arg(long)]
    cpu: Option<usize>,
    /// Wall period = period * time scale.
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Skip mlockall.
    #[arg(long)]
    no_mlockall: bool,
    /// Directory for timing.json and timing.txt (created if missing).
    #[arg(long)]
    out: PathBuf,
}

/// Two inertias coupled by a stiff spring and damper: the shape of a driveline.
#[derive(Clone, Copy)]
struct Plant {
    x: [f64; 4], // theta1, omega1, theta2, omega2
}

impl Plant {
    fn deriv(x: &[f64; 4]) -> [f64; 4] {
        const K: f64 = 5.0e4;
        const C: f64 = 12.0;
        const J1: f64 = 0.2;
        const J2: f64 = 0.05;
        let twist = x[0] - x[2];
        let rate = x[1] - x[3];
        let t = K * twist + C * rate;
        [
            x[1],
            (100.0 - t) / J1,
            x[3],
            (t - 40.0 * x[3].signum()) / J2,
        ]
    }

    fn rk4(&mut self, dt: f64) {
        let add = |a: &[f64; 4], b: &[f64; 4], h: f64| {
            [
                a[0] + h * b[0],
                a[1] + h * b[1],
                a[2] + h * b[2],
                a[3] + h * b[3],
            ]
        };
        let k1 = Self::deriv(&self.x);
        let k2 = Self::deriv(&add(&self.x, &k1, dt / 2.0));
        let k3 = Self::deriv(&add(&self.x, &k2, dt / 2.0));
        let k4 = Self::deriv(&add(&self.x, &k3, dt));
        for i in 0..4 {
            self.x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

struct Synthetic {
    plant: Plant,
    steps_per_tick: u32,
    end_tick: u64,
    safe: bool,
}

impl TickTask for Synthetic {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        let dt = ctx.dt_s / f64::from(self.steps_per_tick.max(1));
        for _ in 0..self.steps_per_tick {
            self.plant.rk4(dt);
        }
        std::hint::black_box(&self.plant.x);
        if ctx.tick + 1 >= self.end_tick {
            TickOutcome::Finish
        } else {
            TickOutcome::Continue
        }
    }
    fn enter_safe_state(&mut self) {
        self.safe = true;
    }
}

/// RK4 steps that take `cost_us` on this machine: the fastest of many short tries, since
/// other load only ever adds time (the median under load came out 7x too slow).
fn calibrate(cost_us: f64) -> u32 {
    if cost_us <= 0.0 {
        return 0;
    }
    let clock = MonotonicClock::new();
    let mut p = Plant { x: [0.0; 4] };
    // Short tries (~0.1 ms), many of them: some run without being preempted.
    let n = 2_000u32;
    let per_step_ns = (0..25)
        .map(|_| {
            let t0 = clock.now_ns();
            for _ in 0..n {
                p.rk4(1e-6);
            }
            std::hint::black_box(&p.x);
            (clock.now_ns() - t0) as f64 / f64::from(n)
        })
        .fold(f64::INFINITY, f64::min);
    ((cost_us * 1e3 / per_step_ns).round() as u32).max(1)
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .init();
    let a = Args::parse();
    let cfg = RtConfig {
        rate_hz: a.rate_hz,
        time_scale: a.time_scale,
        spin_margin_us: a.spin_margin_us,
        sched_fifo_priority: a.priority,
        mlockall: !a.no_mlockall,
        cpu: a.cpu,
        ..RtConfig::default()
    };
    cfg.validate()?;
    let ticks = (a.duration_s * f64::from(a.rate_hz)).round() as u64;
    let steps = calibrate(a.cost_us);
    eprintln!(
        "bench_loop: {} Hz, {} ticks, {} RK4 steps per tick (~{} us), time scale {}",
        a.rate_hz, ticks, steps, a.cost_us, a.time_scale
    );
    let shared = RtShared::new();
    shared.install_signal_handlers()?;
    let task = Synthetic {
        plant: Plant { x: [0.0; 4] },
        steps_per_tick: steps,
        end_tick: ticks,
        safe: false,
    };
    let out = run(task, MonotonicClock::new(), &cfg, shared)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    out.report.write_to_run_dir(&a.out)?;
    let r = &out.report;
    let g = &r.grants;
    println!(
        "bench_loop: ticks={} misses={} miss_rate={:.3e} max_consecutive={} max_lag_us={:.1} \
         wake_p999_us={:.2} wake_max_us={:.1} exec_p99_us={:.2} exec_max_us={:.1} \
         fifo={} mlockall={} cpu={:?} stop={:?}",
        r.ticks,
        r.deadline_misses,
        r.miss_rate,
        r.max_consecutive_misses,
        r.max_lag_us,
        r.wake_latency_us.p999,
        r.wake_latency_us.max,
        r.exec_us.p99,
        r.exec_us.max,
        g.sched_fifo.granted,
        g.mlockall.granted,
        g.cpu,
        r.stop_reason,
    );
    Ok(())
}
