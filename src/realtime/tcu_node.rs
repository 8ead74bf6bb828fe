//! Where the TCU of a real-time run is, and the built-in one: the reference TCU behind its
//! frames on its own node of the in-process virtual bus.

use anyhow::Context;
use dct_can::{Bus, Clock};
use dct_scenario::Scenario;
use dct_tcu::can_tcu::node::NodeReport;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// What a TCU node beside the bench is given: its node of the virtual bus, the run's time
/// scale and clock, and the flag that ends it.
pub struct TcuNodeEnv {
    pub bus: Arc<dyn Bus>,
    /// Wall seconds per simulated second.
    pub time_scale: f64,
    pub clock: Arc<dyn Clock>,
    pub stop: Arc<AtomicBool>,
}

/// A TCU node beside the bench (the built-in TCU, or a test's): runs until `env.stop`, and
/// gives its report for the summary's `bus.tcu` (None: it has none).
pub type TcuNode = Box<dyn FnOnce(TcuNodeEnv) -> anyhow::Result<Option<NodeReport>> + Send>;

/// Where the TCU is.
pub enum TcuPlacement {
    /// A node on the in-process virtual bus, in its own thread.
    Virtual(TcuNode),
    /// On a CAN interface (SocketCAN): the bench only opens it.
    Interface(String),
}

impl TcuPlacement {
    /// The CAN interface the TCU is on; None for a node on the virtual bus.
    pub fn interface(&self) -> Option<&str> {
        match self {
            TcuPlacement::Virtual(_) => None,
            TcuPlacement::Interface(i) => Some(i),
        }
    }
}

/// The built-in TCU: the reference TCU behind its frames ([`dct_tcu::can_tcu::CanTcu`]) with
/// the scenario's calibration, stepping every `cycle_ms` of TCU time on its own thread.
pub fn builtin_tcu(scenario: &Scenario, cycle_ms: f64) -> anyhow::Result<TcuNode> {
    builtin_tcu_silent_from(scenario, cycle_ms, None)
}

/// [`builtin_tcu`], falling silent (every frame it sends dropped) from `silent_from_s` of TCU
/// time on: the scenario's `[faults] tcu_silent_from_s`.
pub fn builtin_tcu_silent_from(
    scenario: &Scenario,
    cycle_ms: f64,
    silent_from_s: Option<f64>,
) -> anyhow::Result<TcuNode> {
    use dct_tcu::can_tcu::node::{run_node_on, NodeOptions};
    let can_tcu = builtin_can_tcu(scenario, cycle_ms, silent_from_s)?;
    Ok(Box::new(move |env: TcuNodeEnv| {
        let opts = NodeOptions {
            time_scale: env.time_scale,
            duration_s: None,
            link: dct_tcu::can_tcu::node::tcu_link(),
        };
        let report = run_node_on(env.clock, env.bus, can_tcu, &opts, None, &env.stop)?;
        Ok(Some(report))
    }))
}

/// The built-in TCU's logic behind its frames, before it is put on a bus: the scenario's
/// calibration, a `cycle_ms` cycle, silent from `silent_from_s` of TCU time on.
pub fn builtin_can_tcu(
    scenario: &Scenario,
    cycle_ms: f64,
    silent_from_s: Option<f64>,
) -> anyhow::Result<dct_tcu::can_tcu::CanTcu> {
    use dct_tcu::can_tcu::{silent_from, CanTcu, CanTcuConfig};
    let dct_scenario::PlantSpec::DriveLine { tcu, .. } = &scenario.plant else {
        anyhow::bail!("{}: not a driveline scenario", scenario.name);
    };
    if !(cycle_ms.is_finite() && cycle_ms > 0.0) {
        anyhow::bail!("--tcu-cycle-ms must be positive, got {cycle_ms}");
    }
    let codec = Arc::new(dct_signals::Codec::embedded().context("the embedded DBC")?);
    let cfg = CanTcuConfig {
        cycle_us: (cycle_ms * 1000.0).round() as u64,
        faults: silent_from_s
            .map(|t| silent_from(&codec, t))
            .unwrap_or_default(),
        ..CanTcuConfig::default()
    };
    CanTcu::new(codec, (**tcu).clone(), cfg).context("the built-in TCU")
}
