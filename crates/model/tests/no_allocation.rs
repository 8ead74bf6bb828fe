//! `step` allocates nothing: a counting global allocator watches a whole run-up's worth of ticks.

use dct_model::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the test's own thread counts: the harness's threads may allocate meanwhile.
    static WATCHED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if WATCHED.with(|w| w.get()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_allocates_nothing() {
    WATCHED.with(|w| w.set(true));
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
    assert!(ALLOCATIONS.load(Ordering::Relaxed) > 0);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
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
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "step allocated {} times", after - before);
    assert!(
        d.outputs().synchro[1].engaged_gear == 2,
        "the run exercised the synchroniser"
    );
}
