//! Where the TCU of a real-time run is, and the built-in one: the reference TCU behind its
//! frames on its own node of the in-process virtual bus.

use anyhow::Context;
use dct_can::{Bus, LinkConfig};
use dct_scenario::Scenario;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// A TCU node beside the bench (the built-in TCU, or a test's): runs on its own node of the
/// virtual bus until `stop`, with the bench's time scale, and reports for the summary.
pub type TcuNode =
    Box<dyn FnOnce(Arc<dyn Bus>, f64, Arc<AtomicBool>) -> anyhow::Result<serde_json::Value> + Send>;

/// Where the TCU is.
pub enum TcuPlacement {
    /// A node on the in-process virtual bus, in its own thread.
    Virtual(TcuNode),
    /// On a CAN interface (SocketCAN): the bench only opens it.
    Interface(String),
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
    use dct_tcu::can_tcu::node::{run_node, NodeOptions};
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
    let can_tcu = CanTcu::new(codec, (**tcu).clone(), cfg).context("the built-in TCU")?;
    Ok(Box::new(move |bus, time_scale, stop| {
        let opts = NodeOptions {
            time_scale,
            duration_s: None,
            link: LinkConfig::default(),
        };
        let report = run_node(bus, can_tcu, &opts, None, &stop)?;
        Ok(serde_json::to_value(report)?)
    }))
}
