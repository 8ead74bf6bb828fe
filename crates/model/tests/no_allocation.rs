//! `step` allocates nothing: a counting global allocator watches a whole run-up's worth of ticks.

use dct_model::*;
#[global_allocator]
static GLOBAL: dct_testkit::CountingAlloc = dct_testkit::CountingAlloc;

#[test]
fn step_allocates_nothing() {
    dct_testkit::start_counting();
    let p: DriveLineParams = toml::from_str(include_str!("../../../bench-configs/dct_paper.toml"))
        .expect("config parses");
    let init = InitialState {
        engine_speed_rpm: 3000.0,
        odd_gear: 1,
        ..Default::default()
    };
    let mut d = DriveLine::new(&p, &init);
    let mut rig = Rig::new(
        &toml::from_str(include_str!("../../../bench-configs/rig_fig3.toml")).expect("rig parses"),
    );
    // The counter works: building allocates.
    let building = dct_testkit::stop_counting();
    assert!(building > 0);
    dct_testkit::start_counting();
    let mut inputs = DriveLineInputs {
        pedal: 1.0,
        ..Default::default()
    };
    for k in 0..20_000u32 {
        let t = f64::from(k) * 1e-4;
        // Launch, synchronise 2nd, cross the clutches: every code path of the step.
        inputs.clutch_force_cmd_n = [(t * 8000.0).min(8000.0), if t > 1.5 { 6000.0 } else { 0.0 }];
        inputs.synchro = [
            SynchroCommand {
                target_gear: 1,
                fork_force_n: 600.0,
            },
            SynchroCommand {
                target_gear: if t > 1.0 { 2 } else { 0 },
                fork_force_n: 600.0,
            },
        ];
        d.step(&inputs, 1e-4);
        rig.step(1e-4);
    }
    let allocations = dct_testkit::stop_counting();
    assert_eq!(allocations, 0, "step allocated {allocations} times");
    assert!(
        d.outputs().synchro[1].engaged_gear == 2,
        "the run exercised the synchroniser"
    );
}
