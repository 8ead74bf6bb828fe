//! Performance figures of the plant: cost of one 100 us tick at the default substep
//! (median, p99, p99.9, max over the whole run-up), for the paper preset and the vehicle preset
//! (the same run-up scenario with `dct_vehicle.toml` as its plant), and wall time of the 10 s
//! run-up in lockstep with the reference TCU, on one core. Prints figures; asserts nothing (see
//! README).
//!
//! cargo run --release --example bench_plant [-- RUNS]

use dct_bench::lockstep::{plant_inputs, run_driveline, tcu_inputs};
use dct_model::{DriveLine, DriveLineParams};
use dct_scenario::{load_toml, PlantSpec, Scenario};
use dct_tcu::Tcu;
use std::path::Path;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let runs: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(5);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/scenarios/runup_a.toml");
    let scenario = Scenario::load(&path)?;
    let vehicle: DriveLineParams =
        load_toml(&Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-configs/dct_vehicle.toml"))?;
    let PlantSpec::DriveLine { params, .. } = &scenario.plant else {
        anyhow::bail!("not a driveline scenario")
    };
    for (name, plant_params) in [
        ("paper preset", params.as_ref()),
        ("vehicle preset", &vehicle),
    ] {
        tick_cost(&scenario, name, plant_params)?;
    }
    // The whole lockstep run-up (plant + TCU + phase statistics), no recording, several times.
    let mut walls: Vec<f64> = (0..runs)
        .map(|_| {
            let t0 = Instant::now();
            let r = run_driveline(&scenario, false, &mut |_| {});
            let wall = t0.elapsed().as_secs_f64();
            if let Err(e) = r {
                eprintln!("run failed: {e}");
            }
            wall
        })
        .collect();
    walls.sort_by(f64::total_cmp);
    let median = walls[walls.len() / 2];
    println!("10 s run-up in lockstep, {runs} runs: median wall {:.3} s ({:.1}x real time), min {:.3} s, max {:.3} s", median, scenario.duration_s / median, walls[0], walls[walls.len() - 1]);
    println!("goals: median tick <= 10 us, run-up < 1 s (>= 10x real time)");
    Ok(())
}

/// Per-tick cost of `plant.step` over the scenario's run-up with these plant parameters, timed one
/// tick at a time.
fn tick_cost(scenario: &Scenario, name: &str, params: &DriveLineParams) -> anyhow::Result<()> {
    let PlantSpec::DriveLine { initial, tcu, .. } = &scenario.plant else {
        anyhow::bail!("not a driveline scenario")
    };
    let dt = scenario.tick_s();
    let ticks = scenario.ticks() as usize;
    let mut plant = DriveLine::new(params, initial);
    let mut controller = Tcu::new((**tcu).clone());
    let mut step_ns = Vec::with_capacity(ticks);
    for k in 0..ticks {
        let d = scenario.driver.sample(k as f64 * dt);
        let cmd = *controller.step(&tcu_inputs(plant.outputs(), &d));
        let inputs = plant_inputs(&cmd, &d);
        let t0 = Instant::now();
        plant.step(&inputs, dt);
        step_ns.push(t0.elapsed().as_nanos() as u64);
    }
    step_ns.sort_unstable();
    let q = |p: f64| step_ns[((ticks as f64 - 1.0) * p) as usize] as f64 / 1000.0;
    println!(
        "{name}: plant tick (100 us, {} substeps of {} us), {} ticks of the run-up:",
        (dt / params.solver.substep_s).round(),
        params.solver.substep_s * 1e6,
        ticks
    );
    println!(
        "  median {:.2} us   p99 {:.2} us   p99.9 {:.2} us   max {:.2} us",
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    );
    Ok(())
}
