//! Helpers shared by the bus tests: the repo root, shipped scenarios, the plant and the codec;
//! child processes ([`child`]) and the software-in-the-loop pair ([`sil`]).
#![allow(dead_code)]

pub mod child;
pub mod sil;

use dct_model::DriveLine;
use dct_scenario::{PlantSpec, Scenario};
use dct_signals::Codec;
use dct_tcu::TcuConfig;
use std::path::PathBuf;
use std::sync::Arc;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scenario(name: &str) -> Scenario {
    let path = root().join("bench-configs/scenarios").join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn driveline(s: &Scenario) -> (DriveLine, TcuConfig) {
    let PlantSpec::DriveLine {
        params,
        initial,
        tcu,
        ..
    } = &s.plant
    else {
        panic!("{} is not a driveline scenario", s.name);
    };
    (DriveLine::new(params, initial), (**tcu).clone())
}

pub fn codec() -> Arc<Codec> {
    Arc::new(Codec::embedded().expect("embedded DBC"))
}

/// A real-time run of `scenario` with `rt` and `opts`, the built-in TCU on the virtual bus.
pub fn run_with_builtin_tcu(
    scenario: &Scenario,
    rt: &dct_rt::RtConfig,
    opts: &dct_bench::realtime::RealtimeOptions,
) -> anyhow::Result<dct_bench::realtime::RealtimeRun> {
    use dct_bench::realtime::{self, TcuPlacement};
    let tcu = TcuPlacement::Virtual(realtime::builtin_tcu(scenario, 1.0)?);
    realtime::run(
        scenario,
        rt,
        opts,
        tcu,
        dct_bench::replay::bench_frames_for,
        dct_rt::RtShared::new(),
    )
}
