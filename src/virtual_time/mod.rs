//! Virtual-time runs (`dct-bench run --clock virtual`): software in the loop as FMI masters
//! and VEOS do it. The bench is the time master: it computes a step of simulated time, tells
//! the TCU with `BENCH_TimeSync`, and waits for `TCU_StepDone` before the next. No wall clock
//! on the simulation path, so a run is bit-for-bit repeatable and as fast as both sides
//! allow. docs/bus.md, "Virtual time", is the protocol.
//!
//! - [`protocol`]: the two frames, encoded and decoded;
//! - [`master`]: the bench's step loop over the bus it owns;
//! - the built-in TCU's side of an in-process run is `dct-tcu --clock virtual`'s own loop
//!   ([`dct_tcu::can_tcu::sil_node`] over the [`dct_sil`] client), on a virtual-bus node;
//! - [`errors`], [`report`]: what can go wrong, and the step report;
//! - [`finish`]: summary.json, step.json and the rest once the loop has ended.

pub mod cli;
pub mod errors;
pub mod finish;
pub mod master;
pub mod protocol;
pub mod report;

pub use errors::StepError;
pub use report::StepReport;

use crate::bench_side::BenchSide;
use crate::realtime::{setup, writer, RealtimeOptions, RealtimeSummary, CANDUMP_FILE};
use anyhow::Context;
use dct_can::{Bus, VirtualBus, VirtualNode};
use dct_rt::{RtConfig, RtShared, StopReason};
use dct_scenario::{Scenario, TcuClock};
use dct_tcu::can_tcu::node::NodeReport;
use dct_tcu::can_tcu::sil_node;
use master::{Master, SimLog};
use std::path::PathBuf;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Default wall time the bench waits for one TCU_StepDone (and the TCU for a TimeSync).
pub const DEFAULT_STEP_TIMEOUT: Duration = Duration::from_secs(10);

/// A TCU side on the in-process virtual bus: given its node, it speaks the protocol until
/// the final TimeSync; its report goes to summary.json's `bus.tcu`.
pub type SilPeer = Box<dyn FnOnce(VirtualNode) -> Result<Option<NodeReport>, String> + Send>;

/// The in-process TCU's thread.
type PeerThread = JoinHandle<Result<Option<NodeReport>, String>>;

/// Where the TCU of a virtual-time run is.
pub enum VirtualTcu {
    /// In process, on its own node of the virtual bus (the built-in TCU, or a test's peer).
    InProcess(SilPeer),
    /// On a CAN interface (`dct-tcu --clock virtual` or a TCU of its own).
    Interface(String),
}

impl VirtualTcu {
    /// The interface the TCU is on; None for a TCU in process.
    pub fn interface(&self) -> Option<&str> {
        match self {
            VirtualTcu::InProcess(_) => None,
            VirtualTcu::Interface(i) => Some(i),
        }
    }
}

/// The built-in TCU under the step protocol (`bench_timeout`: how long it waits for the
/// bench's next TimeSync; `poll`: how long it polls before blocking): the very loop `dct-tcu --clock virtual` runs, on a node of the
/// in-process virtual bus, so an in-process run and a run over an interface step the TCU
/// the same way (tests/integration/virtual_time.rs compares their journals).
pub fn builtin_peer(
    tcu: dct_tcu::can_tcu::CanTcu,
    bench_timeout: Duration,
    poll: Duration,
) -> SilPeer {
    Box::new(move |node: VirtualNode| {
        let config = dct_sil::SilConfig {
            bench_timeout_wall_s: bench_timeout.as_secs_f64(),
            startup_timeout_wall_s: bench_timeout.as_secs_f64(),
            poll_before_block_wall_us: u32::try_from(poll.as_micros()).unwrap_or(u32::MAX),
            ..dct_sil::SilConfig::default()
        };
        let never = std::sync::atomic::AtomicBool::new(false);
        let fd = node.fd_capable();
        let r = sil_node::run_sil_node(Arc::new(node), tcu, &config, None, &never);
        match r.outcome {
            sil_node::SilOutcome::Final => Ok(Some(node_report(r, fd))),
            _ => Err(r.error.unwrap_or_else(|| format!("{:?}", r.outcome))),
        }
    })
}

/// The in-process TCU's report in the shape summary.json's `bus.tcu` has for every TCU node.
fn node_report(r: sil_node::SilNodeReport, fd: bool) -> NodeReport {
    let counts = dct_can::link::LinkCounts {
        rx_frames: r.sil.frames_received,
        tx_frames: r.sil.frames_sent + r.sil.ready_sent + r.sil.step_done_sent,
        ..Default::default()
    };
    NodeReport {
        tcu: r.tcu,
        link: dct_can::LinkReport {
            iface: r.iface,
            fd,
            counts,
            ..Default::default()
        },
        // 0: virtual time, the TCU's time is the bench's SilTime.
        time_scale: 0.0,
        tcu_time_s: r.tcu_time_s,
        wall_s: r.wall_s,
        late_wakeups: r.late_steps,
        tx_refused: 0,
    }
}

/// How a virtual-time run is made: the real-time run's options (output, duration, series,
/// plots; the clock and privileges are not used) and the wall timeout of a step.
pub struct VirtualOptions {
    pub base: RealtimeOptions,
    pub step_timeout: Duration,
}

/// What a virtual-time run hands back (everything is also in the run directory).
pub struct VirtualRun {
    pub dir: PathBuf,
    pub summary: RealtimeSummary,
    /// Why the run stopped before its end on the protocol (also in step.json).
    pub error: Option<StepError>,
}

/// Runs `scenario` in virtual time against `tcu` and writes the run directory. Stops at the
/// end, on `shared.request_stop()` (Ctrl-C), on the silent-TCU abort policy, or on a
/// protocol error; writes every report in each case.
pub fn run<B, F>(
    scenario: &Scenario,
    rt: &RtConfig,
    opts: &VirtualOptions,
    tcu: VirtualTcu,
    make_bench: F,
    shared: Arc<RtShared>,
) -> anyhow::Result<VirtualRun>
where
    B: BenchSide,
    F: Fn(&Scenario) -> Result<B, String>,
{
    let iface = tcu.interface();
    let (prepared, core) = setup::start_plant(
        scenario,
        rt,
        &opts.base,
        iface,
        TcuClock::Virtual,
        make_bench,
    )?;
    let dir = prepared.dir.clone();
    let scenario = &prepared.recorded.scenario;
    let initial = *core.outputs();
    let (bus, peer) = open_bus(tcu)?;
    let (rec_tx, rec_rx) = crossbeam_channel::bounded(crate::realtime::VIRTUAL_RECORD_QUEUE);
    let writer = writer::start_writer(
        &dir,
        scenario,
        &initial,
        prepared.setup.series_every,
        rec_rx,
        0,
        core.mesh_equivalent_masses_kg(),
    )?;
    let log_path = dir.join(CANDUMP_FILE);
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("cannot create {}", log_path.display()))?;
    let log = SimLog::new(Box::new(log), bus.name());
    let started = Instant::now();
    let mut master = Master::new(
        core,
        bus.as_ref(),
        rec_tx,
        log,
        prepared.setup.ticks,
        scenario.tick_s(),
        opts.step_timeout,
        rt.virtual_poll(),
        rt.watchdog.silent_tcu.policy,
    )
    .map_err(anyhow::Error::msg)?;
    // The in-process TCU starts only now, with the bench ready for its first Ready: its
    // startup wait (the step timeout) must not be spent on the bench's own setup, which a
    // loaded VM can stretch to seconds.
    let peer = peer.map(start_peer).transpose()?;
    let (stop_reason, error) = drive(&mut master, &shared);
    let wall = started.elapsed();
    let done = finish::Ended {
        stop_reason,
        error,
        wall,
        peer: join_peer(peer, opts.step_timeout),
    };
    finish::finish(&dir, scenario, &opts.base, master, writer, &initial, done)
}

/// The in-process TCU, not yet started: its node of the virtual bus and its loop.
struct WaitingPeer {
    node: VirtualNode,
    peer: SilPeer,
}

/// The in-process virtual bus with a node for the peer, or the interface.
fn open_bus(tcu: VirtualTcu) -> anyhow::Result<(Arc<dyn Bus>, Option<WaitingPeer>)> {
    match tcu {
        VirtualTcu::InProcess(peer) => {
            // Timestamps of the virtual bus are not used: the log is stamped in simulated time.
            let vbus = VirtualBus::with_clock("vbus0", Arc::new(dct_can::ManualClock::new(0)));
            let buffer = dct_can::virtual_bus::DEFAULT_NODE_BUFFER;
            let (node, bench_node) = (vbus.node(buffer), vbus.node(buffer));
            Ok((Arc::new(bench_node), Some(WaitingPeer { node, peer })))
        }
        VirtualTcu::Interface(iface) => {
            // `unix:NAME`: the host-only datagram pair of dct_sil (a TCU process on a host
            // without CAN in the kernel); anything else is a SocketCAN interface.
            let bus = dct_sil::open_end(&iface, dct_sil::unix_bus::Side::Bench)
                .with_context(|| format!("cannot open interface {iface}"))?;
            Ok((bus, None))
        }
    }
}

/// The in-process TCU's thread, on its node.
fn start_peer(p: WaitingPeer) -> anyhow::Result<PeerThread> {
    let WaitingPeer { node, peer } = p;
    std::thread::Builder::new()
        .name("dct-sil-tcu".into())
        .spawn(move || peer(node))
        .context("cannot start the TCU thread")
}

/// The handshake and every step; the final TimeSync in every case (the TCU then ends).
fn drive<B: BenchSide>(
    master: &mut Master<'_, B>,
    shared: &RtShared,
) -> (StopReason, Option<StepError>) {
    let steps = master.steps();
    let mut k = 0;
    let mut stop = StopReason::Completed;
    let mut result = master.handshake();
    while result.is_ok() && k < steps {
        if shared.stop_requested() {
            stop = StopReason::Stopped;
            break;
        }
        result = master.step(k);
        k += 1;
        if master.aborted {
            stop = StopReason::Aborted(dct_rt::Condition::SilentTcu);
            break;
        }
    }
    // The TCU may be gone (a bus error): its absence is already the error reported.
    let _ = master.finish(k);
    match result {
        Ok(()) => (stop, None),
        Err(e) => (StopReason::Stopped, Some(e)),
    }
}

/// Waits for the in-process TCU's thread, at most `timeout` (a peer that never returns is
/// left behind and reported, the run does not hang on it).
fn join_peer(peer: Option<PeerThread>, timeout: Duration) -> (Option<NodeReport>, Option<String>) {
    let Some(t) = peer else {
        return (None, None);
    };
    let started = Instant::now();
    while !t.is_finished() {
        if started.elapsed() >= timeout {
            return (
                None,
                Some("the TCU thread did not end after the final TimeSync".into()),
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    match t.join() {
        Ok(Ok(r)) => (r, None),
        Ok(Err(e)) => (None, Some(format!("TCU node failed: {e}"))),
        Err(_) => (None, Some("TCU thread panicked".into())),
    }
}
