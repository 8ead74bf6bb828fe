//! Setting a real-time run up: the run directory with `config.json` (the scenario as replay
//! will read it back), the bus (the built-in TCU's thread on the virtual bus, or a CAN
//! interface) and the bench's link threads with the candump log.

use super::tcu_node::{TcuNodeEnv, TcuPlacement};
use super::{bus_priority, fifo_for_this_thread, RealtimeOptions, CANDUMP_FILE};
use crate::bench_side::BenchSide;
use crate::plant_core::PlantCore;
use crate::run_config::{RecordedConfig, RunSetup, CONFIG_FILE};
use anyhow::Context;
use dct_can::{link, Bus, Clock, LinkConfig, LinkHandle, LinkReport, SimPort};
use dct_rt::RtConfig;
use dct_scenario::Scenario;
use dct_tcu::can_tcu::node::NodeReport;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::thread::JoinHandle;

/// The run directory, made, with its `config.json` written.
pub struct PreparedRun {
    pub dir: PathBuf,
    pub setup: RunSetup,
    /// The config as replay will read it back: the run uses these same bits.
    pub recorded: RecordedConfig,
}

/// Creates the run directory and writes `config.json`.
pub fn prepare_run_dir(
    scenario: &Scenario,
    rt: &RtConfig,
    opts: &RealtimeOptions,
    iface: Option<&str>,
    clock: dct_scenario::TcuClock,
) -> anyhow::Result<PreparedRun> {
    let dir = opts.out.clone();
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create run directory {}", dir.display()))?;
    let duration_s = opts.duration_s.unwrap_or(scenario.duration_s);
    if !(duration_s.is_finite() && duration_s > 0.0) {
        anyhow::bail!("--duration-s must be a positive number of seconds, got {duration_s}");
    }
    let ticks = (duration_s * scenario.rate_hz).round().max(1.0) as u64;
    let setup = RunSetup {
        ticks,
        iface: iface.map(str::to_string),
        builtin_tcu: iface.is_none(),
        tcu_cycle_ms: opts.tcu_cycle_ms,
        series_every: opts.series_every.max(1),
        bench_version: env!("CARGO_PKG_VERSION").to_string(),
        clock,
    };
    let json = RecordedConfig::to_json(scenario, rt, &setup).map_err(anyhow::Error::msg)?;
    let recorded = RecordedConfig::from_json(&json)
        .map_err(|e| anyhow::anyhow!("the run config does not read back: {e}"))?;
    std::fs::write(dir.join(CONFIG_FILE), &json)
        .with_context(|| format!("cannot write {}", dir.join(CONFIG_FILE).display()))?;
    Ok(PreparedRun {
        dir,
        setup,
        recorded,
    })
}

/// A run's start, whatever its clock: the run directory with `config.json`, and the plant
/// core over the bench side `make_bench` builds for the scenario as recorded (the very bits
/// replay will read back). The run goes on with `.recorded.scenario`.
pub fn start_plant<B, F>(
    scenario: &Scenario,
    rt: &RtConfig,
    opts: &RealtimeOptions,
    iface: Option<&str>,
    clock: dct_scenario::TcuClock,
    make_bench: F,
) -> anyhow::Result<(PreparedRun, PlantCore<B>)>
where
    B: BenchSide,
    F: Fn(&Scenario) -> Result<B, String>,
{
    let prepared = prepare_run_dir(scenario, rt, opts, iface, clock)?;
    let scenario = &prepared.recorded.scenario;
    let bench = make_bench(scenario).map_err(anyhow::Error::msg)?;
    let core = PlantCore::new(scenario, bench).map_err(anyhow::Error::msg)?;
    Ok((prepared, core))
}

/// The bus of a run besides the bench's port: its link threads, and the TCU's thread when
/// the TCU is built in.
pub struct RunBus {
    link: LinkHandle,
    tcu_thread: Option<JoinHandle<anyhow::Result<Option<NodeReport>>>>,
    /// Set when the run ends: stops the built-in TCU.
    pub tcu_stop: Arc<AtomicBool>,
}

impl RunBus {
    /// The loop could not run: stop the link, wait for the TCU, report nothing.
    pub fn abandon(self) {
        let _ = self.link.stop();
        if let Some(t) = self.tcu_thread {
            let _ = t.join();
        }
    }

    /// Waits for the TCU's thread (after `tcu_stop`) and stops the link: the built-in TCU's
    /// report (None for an external TCU) or why there is none, and the link's report.
    pub fn finish(self) -> (Option<NodeReport>, Option<String>, LinkReport) {
        let (tcu, error) = match self.tcu_thread.map(|t| t.join()) {
            None => (None, None),
            Some(Ok(Ok(report))) => (report, None),
            Some(Ok(Err(e))) => (None, Some(format!("TCU node failed: {e:#}"))),
            Some(Err(_)) => (None, Some("TCU thread panicked".into())),
        };
        (tcu, error, self.link.stop())
    }
}

/// The bench's link: its tx thread never parks (the sim thread's `try_send` must never wake
/// a parked thread: a futex call of 10-15 µs on nearly every tick); it sleeps until the
/// next bench frames the sim thread announces, then looks every 10 µs until they are
/// there, and every 100 µs when they are late (simulated time stretched by the run's time
/// scale); threads named `bench-can-*`.
pub fn bench_link(rt: &RtConfig) -> LinkConfig {
    LinkConfig {
        tx_wait: dct_can::TxWait::Announced,
        time_scale: rt.time_scale,
        thread_prefix: "bench-can".into(),
        ..LinkConfig::default()
    }
}

/// The TCU's node (built-in: its thread on the virtual bus; external: the CAN interface
/// opened) and the bench's link threads with the candump log in `dir`: the sim thread's
/// port to them, and the rest.
/// Every frame's timestamp, and the built-in TCU's time, come from `clock`.
pub fn start_bus(
    tcu: TcuPlacement,
    rt: &RtConfig,
    dir: &Path,
    clock: Arc<dyn Clock>,
) -> anyhow::Result<(SimPort, RunBus)> {
    let codec = Arc::new(dct_signals::Codec::embedded().context("the embedded DBC")?);
    let tcu_stop = Arc::new(AtomicBool::new(false));
    let (bench_bus, tcu_thread): (Arc<dyn Bus>, Option<JoinHandle<_>>) = match tcu {
        TcuPlacement::Virtual(node) => {
            let vbus = dct_can::VirtualBus::with_clock("vbus0", clock.clone());
            let tcu_bus: Arc<dyn Bus> =
                Arc::new(vbus.node(dct_can::virtual_bus::DEFAULT_NODE_BUFFER));
            let bench_bus: Arc<dyn Bus> =
                Arc::new(vbus.node(dct_can::virtual_bus::DEFAULT_NODE_BUFFER));
            let env = TcuNodeEnv {
                bus: tcu_bus,
                time_scale: rt.time_scale,
                clock: clock.clone(),
                stop: tcu_stop.clone(),
            };
            let prio = bus_priority(rt);
            let t = std::thread::Builder::new()
                .name("dct-tcu".into())
                .spawn(move || {
                    // The TCU stands for hardware of its own: schedule it (and the link
                    // threads it starts, which inherit this) ahead of ordinary load.
                    fifo_for_this_thread(prio);
                    node(env)
                })
                .context("cannot start the TCU thread")?;
            (bench_bus, Some(t))
        }
        TcuPlacement::Interface(iface) => {
            let bus = dct_can::SocketCanBus::open(&iface)
                .with_context(|| format!("cannot open CAN interface {iface}"))?;
            (Arc::new(bus), None)
        }
    };
    // The link judges its frames against what the TCU tolerates, as the stall watch
    // judges the ticks.
    let timeouts = super::stall_watch::reference_tcu_timeouts()?;
    let log_path = dir.join(CANDUMP_FILE);
    let log =
        File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
    // Started from a short-lived thread at the bus priority, which the link threads inherit.
    let prio = bus_priority(rt);
    let (port, link) = std::thread::scope(|s| {
        s.spawn(|| {
            fifo_for_this_thread(prio);
            link::start(
                bench_bus,
                codec,
                clock,
                &LinkConfig {
                    peer_timeouts: timeouts,
                    ..bench_link(rt)
                },
                Some(Box::new(BufWriter::new(log))),
            )
        })
        .join()
        .map_err(|_| std::io::Error::other("the link starter thread panicked"))?
    })
    .context("cannot start the bench's CAN link threads")?;
    let bus = RunBus {
        link,
        tcu_thread,
        tcu_stop,
    };
    Ok((port, bus))
}

#[cfg(test)]
mod tests {
    use super::bench_link;
    use std::time::Duration;

    #[test]
    fn the_bench_link_polls_by_the_runs_time_scale() {
        let rt = |time_scale| dct_rt::RtConfig {
            time_scale,
            ..dct_rt::RtConfig::default()
        };
        assert_eq!(bench_link(&rt(1.0)).tx_poll(), Duration::from_micros(100));
        assert_eq!(bench_link(&rt(50.0)).tx_poll(), Duration::from_millis(5));
        assert_eq!(bench_link(&rt(50.0)).tx_wait, dct_can::TxWait::Announced);
    }
}
