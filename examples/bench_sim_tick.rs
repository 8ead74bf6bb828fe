//! Where the sim thread's time goes: the per-tick work of `dct-bench run`'s sim
//! thread, rebuilt from the public APIs and timed part by part, without the executive (or
//! inside it, `--pace executive`):
//!
//! - `rx`        drain the link's rx queue, apply each TCU frame, push a Frame record
//! - `commands`  driver sample + the bench's commands in force (supervision, fallback)
//! - `plant`     `DriveLine::step` (the physics)
//! - `transmit`  the bench frames due, queued to the link's tx thread
//! - `record`    build the TickRecord and `try_send` it to the writer thread
//! - `digest`    `TickRecord::digest` (done by the WRITER in the real path; timed here for cost)
//! - `misc`      status snapshot, silent-TCU flag, gear: the rest of `SimTask::tick`
//! - `tick`      all of the above but `digest`, the figure to compare with `exec_us`
//!
//! The built-in TCU runs on the virtual bus and a writer thread drains the records (and
//! digests them) as in the real run, so queues and caches see the same traffic. Pacing:
//! `sleep` waits for each 100 us release with clock_nanosleep (the core idles or runs other
//! threads in between, as with the executive's sleep phase), `spin` busy-waits (a dedicated
//! core), `none` runs back to back (hot caches, like `bench_plant`), `executive` runs the
//! same work as the task of `dct_rt::run` (sleep, then spin; its `exec_us` printed beside
//! the parts). `--writer poll` makes the writer poll its queue instead of parking in
//! `recv`, `--tx poll` sends the bench frames through a relay thread polling every 100 us
//! instead of waking the link's parked tx thread (the two proposed fixes, docs/timing.md).
//! Prints mean / median / p99 / p99.9 / max per part; asserts nothing.
//!
//! cargo run --release --example bench_sim_tick -- --pace sleep --duration-s 5 --cpu 1 --priority 80
//! cargo run --release --example bench_sim_tick -- --pace executive --writer poll --tx poll \
//!     --spin-margin-us 100 --cpu 1 --priority 80

use anyhow::Context;
use crossbeam_channel::Sender;
use dct_bench::frames::{BenchFrames, BenchState, BenchStatus};
use dct_bench::realtime::{builtin_tcu, Record, TickRecord, RECORD_QUEUE};
use dct_bench::replay::bench_frames_for;
use dct_can::{
    link, Bus, Clock, Frame, LinkConfig, LinkHandle, PeerHealth, SimPort, SystemClock, VirtualBus,
};
use dct_model::DriveLine;
use dct_rt::{
    MonotonicClock, RtConfig, RtShared, TickContext, TickOutcome, TickTask, TimingReport,
};
use dct_scenario::{DriverProfile, PlantSpec, Scenario};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

const PARTS: [&str; 8] = [
    "rx", "commands", "plant", "transmit", "record", "misc", "tick", "digest",
];

#[derive(Clone, Copy, PartialEq)]
enum Pace {
    Sleep,
    Spin,
    None,
    /// Inside `dct_rt::run`, to compare the parts with the executive's own `exec_us`.
    Executive,
}

struct Args {
    duration_s: f64,
    pace: Pace,
    cpu: Option<usize>,
    priority: u8,
    /// The writer polls the queue (sleeping 1 ms when empty) instead of blocking on it.
    writer_poll: bool,
    /// Bench frames go through a relay thread that polls every 100 us (what the link's tx
    /// thread would do with the proposed fix) instead of waking the parked tx thread.
    tx_poll: bool,
    /// For `--pace executive`: the executive's spin margin (default half the period).
    spin_margin_us: Option<f64>,
}

const USAGE: &str = "usage: bench_sim_tick [--duration-s S] [--pace sleep|spin|none|executive] \
     [--writer block|poll] [--tx direct|poll] [--cpu N] [--priority P] [--spin-margin-us M]";

fn parse_args() -> anyhow::Result<Args> {
    let mut a = Args {
        duration_s: 5.0,
        pace: Pace::Sleep,
        cpu: None,
        priority: 0,
        writer_poll: false,
        tx_poll: false,
        spin_margin_us: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--duration-s" => a.duration_s = value()?.parse().context("--duration-s")?,
            "--cpu" => a.cpu = Some(value()?.parse().context("--cpu")?),
            "--priority" => a.priority = value()?.parse().context("--priority")?,
            "--spin-margin-us" => {
                a.spin_margin_us = Some(value()?.parse().context("--spin-margin-us")?)
            }
            "--writer" => {
                a.writer_poll = match value()?.as_str() {
                    "block" => false,
                    "poll" => true,
                    other => anyhow::bail!("--writer block|poll, not {other}"),
                }
            }
            "--tx" => {
                a.tx_poll = match value()?.as_str() {
                    "direct" => false,
                    "poll" => true,
                    other => anyhow::bail!("--tx direct|poll, not {other}"),
                }
            }
            "--pace" => {
                a.pace = match value()?.as_str() {
                    "sleep" => Pace::Sleep,
                    "spin" => Pace::Spin,
                    "none" => Pace::None,
                    "executive" => Pace::Executive,
                    other => anyhow::bail!("--pace sleep|spin|none|executive, not {other}"),
                }
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => anyhow::bail!("unknown option {other}; {USAGE}"),
        }
    }
    if !(a.duration_s.is_finite() && a.duration_s > 0.0) {
        anyhow::bail!("--duration-s must be positive");
    }
    Ok(a)
}

/// Per-part samples, ns, preallocated so the timed loop never allocates.
struct Samples {
    ns: Vec<Vec<u32>>,
}

impl Samples {
    fn new(ticks: usize) -> Self {
        Samples {
            ns: PARTS.iter().map(|_| Vec::with_capacity(ticks)).collect(),
        }
    }
    fn push(&mut self, part: usize, ns: u64) {
        self.ns[part].push(ns.min(u64::from(u32::MAX)) as u32);
    }
    fn print(&mut self) {
        println!(
            "{:<10} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "part [us]", "mean", "median", "p99", "p99.9", "max"
        );
        for (name, v) in PARTS.iter().zip(self.ns.iter_mut()) {
            if v.is_empty() {
                continue;
            }
            v.sort_unstable();
            let q = |p: f64| f64::from(v[((v.len() - 1) as f64 * p) as usize]) / 1e3;
            let mean = v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64 / 1e3;
            println!(
                "{name:<10} {mean:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
                q(0.5),
                q(0.99),
                q(0.999),
                q(1.0)
            );
        }
    }
}

fn main() -> anyhow::Result<()> {
    let args = parse_args()?;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml");
    let scenario = Scenario::load(&path)?;
    let PlantSpec::DriveLine {
        params, initial, ..
    } = &scenario.plant
    else {
        anyhow::bail!("not a driveline scenario")
    };
    let dt_s = scenario.tick_s();
    let period_ns = (dt_s * 1e9).round() as u64;
    let ticks = (args.duration_s / dt_s).round() as usize;

    let bus = BusRig::start(&scenario)?;
    let mut relay = TxRelay::start(&bus.port, args.tx_poll);
    let (rec_tx, writer) = start_writer(args.writer_poll);
    let bench: BenchFrames = bench_frames_for(&scenario).map_err(anyhow::Error::msg)?;
    let shared = RtShared::new();
    let work = Work {
        plant: DriveLine::new(params, initial),
        health: bench.health(),
        bench,
        driver: scenario.driver.clone(),
        port: bus.port.clone(),
        tx_frames: relay.queue.take(),
        records: rec_tx,
        shared: shared.clone(),
        clock: MonotonicClock::new(),
        dt_s,
        period_ns,
        end_tick: ticks as u64,
        samples: Samples::new(ticks),
        dropped: 0,
        refused: 0,
        frames_in: 0,
        digest_acc: 0,
    };
    let (work, exec_report) = run_paced(work, &args, shared, ticks as u64)?;
    bus.tcu_stop.store(true, Ordering::Release);
    let Work {
        records,
        mut samples,
        dropped,
        refused,
        frames_in,
        digest_acc,
        ..
    } = work;
    drop(records);
    let writer_acc = writer
        .join()
        .map_err(|_| anyhow::anyhow!("writer panicked"))?;
    relay.stop();
    bus.stop();
    std::hint::black_box((digest_acc, writer_acc));

    print_setup(&args, ticks);
    println!(
        "frames in {frames_in}, records dropped {dropped}, tx refused {refused}, \
         size_of::<Record>() = {} B, size_of::<DriveLineOutputs>() = {} B",
        std::mem::size_of::<Record>(),
        std::mem::size_of::<dct_model::DriveLineOutputs>()
    );
    samples.print();
    if let Some(r) = exec_report {
        print_executive(&r);
    }
    Ok(())
}

/// The bus as `realtime::run` builds it: the built-in TCU node on a virtual bus, the bench's
/// link threads on another node of it.
struct BusRig {
    port: Arc<SimPort>,
    link: LinkHandle,
    tcu: std::thread::JoinHandle<()>,
    tcu_stop: Arc<AtomicBool>,
}

impl BusRig {
    fn start(scenario: &Scenario) -> anyhow::Result<BusRig> {
        let codec = Arc::new(dct_signals::Codec::embedded().context("the embedded DBC")?);
        let bus_clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
        let vbus = VirtualBus::with_clock("vbus0", bus_clock.clone());
        let node_buffer = dct_can::virtual_bus::DEFAULT_NODE_BUFFER;
        let tcu_bus: Arc<dyn Bus> = Arc::new(vbus.node(node_buffer));
        let bench_bus: Arc<dyn Bus> = Arc::new(vbus.node(node_buffer));
        let tcu_stop = Arc::new(AtomicBool::new(false));
        let node = builtin_tcu(scenario, 1.0)?;
        let env = dct_bench::realtime::TcuNodeEnv {
            bus: tcu_bus,
            time_scale: 1.0,
            clock: bus_clock.clone(),
            stop: tcu_stop.clone(),
        };
        let tcu = std::thread::spawn(move || {
            // The node's report is none of this benchmark's figures.
            let _ = node(env);
        });
        let (port, link) = link::start(
            bench_bus,
            codec,
            bus_clock,
            &LinkConfig::default(),
            Some(Box::new(std::io::sink())),
        )?;
        Ok(BusRig {
            port: Arc::new(port),
            link,
            tcu,
            tcu_stop,
        })
    }

    fn stop(self) {
        let _ = self.link.stop();
        let _ = self.tcu.join();
    }
}

/// `--tx poll`: a thread that relays the bench frames to the link every 100 us.
struct TxRelay {
    /// The relay's queue; None without `--tx poll` (frames go straight to the link).
    queue: Option<Sender<Frame>>,
    thread: Option<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

impl TxRelay {
    fn start(port: &Arc<SimPort>, tx_poll: bool) -> TxRelay {
        let stop = Arc::new(AtomicBool::new(false));
        if !tx_poll {
            return TxRelay {
                queue: None,
                thread: None,
                stop,
            };
        }
        let (to_relay, from_sim) = crossbeam_channel::bounded::<Frame>(1024);
        let (port, flag) = (port.clone(), stop.clone());
        let t = std::thread::spawn(move || {
            while !flag.load(Ordering::Acquire) {
                while let Ok(f) = from_sim.try_recv() {
                    let _ = port.try_send(f);
                }
                std::thread::sleep(std::time::Duration::from_micros(100));
            }
        });
        TxRelay {
            queue: Some(to_relay),
            thread: Some(t),
            stop,
        }
    }

    fn stop(self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread {
            let _ = t.join();
        }
    }
}

/// The writer: drains and digests, as the real one does (minus the file). Returns the XOR of
/// the digests, so that the work is not optimised away.
fn start_writer(poll: bool) -> (Sender<Record>, std::thread::JoinHandle<u64>) {
    let (rec_tx, rec_rx) = crossbeam_channel::bounded::<Record>(RECORD_QUEUE);
    let writer = std::thread::spawn(move || {
        let mut acc = 0u64;
        let mut handle = |r: Record| {
            if let Record::Tick(t) = r {
                acc ^= t.digest().whole;
            }
        };
        if poll {
            // Never parked on the channel, so the sim thread's try_send never has a
            // receiver to wake (no futex call on the sim thread).
            loop {
                match rec_rx.try_recv() {
                    Ok(r) => handle(r),
                    Err(crossbeam_channel::TryRecvError::Empty) => {
                        std::thread::sleep(std::time::Duration::from_millis(1))
                    }
                    Err(crossbeam_channel::TryRecvError::Disconnected) => break,
                }
            }
        } else {
            // As `realtime::Writer::run`: parked in recv whenever the queue is empty.
            for r in rec_rx.iter() {
                handle(r);
            }
        }
        acc
    });
    (rec_tx, writer)
}

/// Runs `ticks` ticks of `work` paced as `--pace` says; with `--pace executive`, also the
/// executive's timing report.
fn run_paced(
    mut work: Work,
    args: &Args,
    shared: Arc<RtShared>,
    ticks: u64,
) -> anyhow::Result<(Work, Option<TimingReport>)> {
    let cfg = RtConfig {
        sched_fifo_priority: args.priority,
        mlockall: args.priority > 0,
        pin_cpu: args.cpu.is_some(),
        cpu: args.cpu,
        ..RtConfig::default()
    };
    if args.pace == Pace::Executive {
        let cfg = RtConfig {
            spin_margin_us: args.spin_margin_us,
            ..cfg
        };
        let out = dct_rt::run(work, MonotonicClock::new(), &cfg, shared)?;
        return Ok((out.task, Some(out.report)));
    }
    // This thread is the "sim thread": the privileges the executive would ask for. It paces
    // itself, so SCHED_FIFO even where the executive would pick SCHED_DEADLINE (throttling off).
    if args.cpu.is_some() || args.priority > 0 {
        let cfg = RtConfig {
            scheduler: Some(dct_rt::Scheduler::Fifo),
            ..cfg
        };
        let g = dct_rt::sched::apply_to_current_thread(&cfg);
        eprintln!(
            "sim thread: fifo {} mlockall {} cpu {:?}",
            g.sched_fifo.granted, g.mlockall.granted, g.cpu
        );
    }
    let clock = MonotonicClock::new();
    let period_ns = work.period_ns;
    let start = clock.now_ns() + period_ns;
    for k in 0..ticks {
        let release = start + k * period_ns;
        match args.pace {
            Pace::Sleep => clock.sleep_until_ns(release),
            Pace::Spin => {
                clock.spin_until_ns(release);
            }
            Pace::None | Pace::Executive => {}
        }
        work.step(k);
    }
    Ok((work, None))
}

/// The line that says how the figures were taken.
fn print_setup(args: &Args, ticks: usize) {
    let pace = match args.pace {
        Pace::Sleep => "sleep (clock_nanosleep to each release)",
        Pace::Spin => "spin (busy-wait to each release)",
        Pace::None => "none (back to back)",
        Pace::Executive => "the executive (dct_rt::run: sleep, then spin)",
    };
    println!(
        "sim-thread work per tick, {ticks} ticks of runup_a, pace {pace}, writer {}, tx {}, \
         cpu {:?}, fifo {}",
        if args.writer_poll {
            "polls (1 ms)"
        } else {
            "blocks in recv"
        },
        if args.tx_poll {
            "via a 100 us polling relay"
        } else {
            "to the link (blocking tx thread)"
        },
        args.cpu,
        args.priority
    );
}

/// The executive's own figures, to compare with the parts.
fn print_executive(r: &TimingReport) {
    println!(
        "executive: exec_us p50 {:.2} p99 {:.2} p99.9 {:.2} max {:.1}; wake p99.9 {:.1} us; \
         misses {} ({:.2e}); spin margin {} us",
        r.exec_us.p50,
        r.exec_us.p99,
        r.exec_us.p999,
        r.exec_us.max,
        r.wake_latency_us.p999,
        r.deadline_misses,
        r.miss_rate,
        r.spin_margin_us
    );
}

/// The sim thread's work of one tick, as `realtime::SimTask::tick` does it, timed by part.
struct Work {
    plant: DriveLine,
    bench: BenchFrames,
    health: Arc<PeerHealth>,
    driver: DriverProfile,
    port: Arc<SimPort>,
    /// `--tx poll`: the relay's queue, instead of the link's tx queue.
    tx_frames: Option<Sender<Frame>>,
    records: Sender<Record>,
    shared: Arc<RtShared>,
    clock: MonotonicClock,
    dt_s: f64,
    period_ns: u64,
    end_tick: u64,
    samples: Samples,
    dropped: u64,
    refused: u64,
    frames_in: u64,
    digest_acc: u64,
}

impl Work {
    fn step(&mut self, k: u64) {
        let clock = &self.clock;
        let now_us = k * self.period_ns / 1000;
        let t0 = clock.now_ns();
        while let Some(rx) = self.port.try_recv() {
            self.bench.on_rx(now_us, &rx.frame);
            self.frames_in += 1;
            let r = Record::Frame {
                tick: k,
                frame: rx.frame,
            };
            if self.records.try_send(r).is_err() {
                self.dropped += 1;
            }
        }
        let t1 = clock.now_ns();
        let driver = self.driver.sample(k as f64 * self.dt_s);
        let commands = self.bench.commands(now_us);
        let inputs = commands.plant_inputs(&driver);
        let t2 = clock.now_ns();
        self.plant.step(&inputs, self.dt_s);
        let t3 = clock.now_ns();
        let status = BenchStatus {
            sim_time_s: k as f64 * self.dt_s,
            deadline_misses: self.shared.status().deadline_misses,
            state: BenchState::Running,
        };
        let o = *self.plant.outputs();
        let (port, relay, refused) = (&self.port, &self.tx_frames, &mut self.refused);
        self.bench.transmit(now_us, &o, &driver, &status, |f| {
            let sent = match relay {
                Some(q) => q.try_send(f).is_ok(),
                None => port.try_send(f),
            };
            if !sent {
                *refused += 1;
            }
        });
        let t4 = clock.now_ns();
        let tcu_out = commands.tcu_outputs();
        let record = TickRecord {
            tick: k,
            outputs: *self.plant.outputs(),
            tcu: tcu_out,
            inputs,
        };
        if self.records.try_send(Record::Tick(record)).is_err() {
            self.dropped += 1;
        }
        let t5 = clock.now_ns();
        self.shared.set_tcu_silent(self.health.is_silent());
        std::hint::black_box(tcu_out.current_gear);
        let t6 = clock.now_ns();
        self.digest_acc ^= record.digest().whole;
        let t7 = clock.now_ns();
        let spans = [
            (t0, t1),
            (t1, t2),
            (t2, t3),
            (t3, t4),
            (t4, t5),
            (t5, t6),
            (t0, t6),
            (t6, t7),
        ];
        for (i, (a, b)) in spans.into_iter().enumerate() {
            self.samples.push(i, b - a);
        }
    }
}

impl TickTask for Work {
    fn tick(&mut self, ctx: &TickContext) -> TickOutcome {
        self.step(ctx.tick);
        if ctx.tick + 1 >= self.end_tick {
            TickOutcome::Finish
        } else {
            TickOutcome::Continue
        }
    }
    fn enter_safe_state(&mut self) {}
    fn queue_overflows(&self) -> u64 {
        self.dropped + self.refused
    }
}
