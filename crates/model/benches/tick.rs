//! Cost of one 100 us tick of the driveline at the default substep, and the 10 s run-up's
//! tick loop as a whole (plant only, open-loop launch and 1-2 shift commands).

use criterion::{criterion_group, criterion_main, Criterion};
use dct_model::*;
use std::hint::black_box;

fn plant() -> DriveLine {
    let p: DriveLineParams = toml::from_str(include_str!("../../../bench-configs/dct_paper.toml"))
        .expect("config parses");
    DriveLine::new(
        &p,
        &InitialState {
            engine_speed_rpm: 3000.0,
            vehicle_speed_km_h: 30.0,
            odd_gear: 1,
            clutch1_force_n: 10_000.0,
            ..Default::default()
        },
    )
}

fn tick(c: &mut Criterion) {
    let mut d = plant();
    let inputs = DriveLineInputs {
        pedal: 1.0,
        clutch_force_cmd_n: [10_000.0, 0.0],
        synchro: [
            SynchroCommand {
                target_gear: 1,
                fork_force_n: 600.0,
            },
            SynchroCommand::default(),
        ],
        ..Default::default()
    };
    // Settle into steady 1st-gear running with rattling idlers.
    for _ in 0..5000 {
        d.step(&inputs, 1e-4);
    }
    c.bench_function("driveline tick 100 us (20 substeps of 5 us)", |b| {
        b.iter(|| black_box(d.step(black_box(&inputs), 1e-4).time_s))
    });
    let rig_p: RigParams =
        toml::from_str(include_str!("../../../bench-configs/rig_fig3.toml")).expect("rig parses");
    let mut rig = Rig::new(&rig_p);
    c.bench_function("rig tick 100 us", |b| {
        b.iter(|| black_box(rig.step(1e-4).time_s))
    });
}

criterion_group!(benches, tick);
criterion_main!(benches);
