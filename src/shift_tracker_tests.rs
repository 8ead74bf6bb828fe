//! Hand-made TCU phases: which shift records they make.
use super::*;
use crate::phase_tracker::tests::tcu;

const DT: f64 = 1e-4;

/// Runs the (phase, gear, target, ticks) steps; gives (from, to, start tick, end tick,
/// completed) of each shift, and the launches.
/// (from, to, start tick, end tick, completed).
type Got = (u8, u8, u64, u64, bool);

fn shifts_of(steps: &[(ShiftPhase, u8, u8, u64)]) -> (Vec<Got>, usize) {
    let mut t = ShiftTracker::new(QualitySettings::default(), DT);
    let o = DriveLineOutputs::default();
    let mut k = 0u64;
    for &(phase, gear, target, n) in steps {
        for _ in 0..n {
            t.tick(k as f64 * DT, &tcu(phase, gear, target), &o);
            k += 1;
        }
    }
    let (shifts, launches) = t.finish(k as f64 * DT);
    let tick = |s: f64| (s / DT).round() as u64;
    let got = shifts
        .iter()
        .map(|s| {
            (
                s.from,
                s.to,
                tick(s.t_start_s),
                tick(s.t_end_s),
                s.completed,
            )
        })
        .collect();
    (got, launches.len())
}

use ShiftPhase::{Crossing, Inertia, Launch, Preselect, Running};

#[test]
fn back_to_back_shifts_with_a_few_ms_of_running_between_are_two_records() {
    let (got, launches) = shifts_of(&[
        (Launch, 1, 1, 100),
        (Running, 1, 1, 100),
        (Preselect, 1, 2, 100),
        (Crossing, 1, 2, 50),
        (Inertia, 1, 2, 50),
        (Running, 2, 2, 30), // 3 ms of 2nd
        (Preselect, 2, 3, 100),
        (Crossing, 2, 3, 50),
        (Inertia, 2, 3, 50),
        (Running, 3, 3, 100),
    ]);
    assert_eq!(
        got,
        [(1, 2, 200, 400, true), (2, 3, 430, 630, true)],
        "two shifts"
    );
    assert_eq!(launches, 1);
}

#[test]
fn a_shift_straight_after_an_inertia_phase_starts_its_own_record() {
    let (got, _) = shifts_of(&[
        (Running, 1, 1, 100),
        (Crossing, 1, 2, 50),
        (Inertia, 1, 2, 50),
        (Preselect, 2, 3, 100), // no running 2 at all
        (Crossing, 2, 3, 50),
        (Inertia, 2, 3, 50),
        (Crossing, 2, 3, 20), // the TCU crosses again: a new record
        (Inertia, 2, 3, 30),
        (Running, 3, 3, 10),
    ]);
    assert_eq!(
        got,
        [
            (1, 2, 100, 200, true),
            (2, 3, 200, 400, true),
            (2, 3, 400, 450, true)
        ]
    );
}

#[test]
fn a_skip_shift_is_one_record() {
    let (got, _) = shifts_of(&[
        (Running, 1, 1, 100),
        (Preselect, 1, 3, 80),
        (Crossing, 1, 3, 40),
        (Inertia, 1, 3, 60),
        (Running, 3, 3, 100),
    ]);
    assert_eq!(got, [(1, 3, 100, 280, true)]);
}

#[test]
fn a_downshift_during_an_upshift_s_synchronisation_is_its_own_shift() {
    // Running 2, 3rd being synchronised, then a kickdown: the TCU gives up 3rd for 1st.
    let (got, _) = shifts_of(&[
        (Running, 2, 2, 100),
        (Preselect, 2, 3, 70),
        (Preselect, 2, 1, 60),
        (Crossing, 2, 1, 40),
        (Inertia, 2, 1, 50),
        (Running, 1, 1, 100),
    ]);
    assert_eq!(
        got,
        [(2, 3, 100, 170, false), (2, 1, 170, 320, true)],
        "the abandoned 2-3 did not complete"
    );
}

#[test]
fn a_shift_under_way_when_the_run_ends_is_kept_not_completed() {
    let (got, _) = shifts_of(&[(Running, 1, 1, 10), (Crossing, 1, 2, 20)]);
    assert_eq!(got, [(1, 2, 10, 30, false)]);
}

#[test]
fn tie_up_is_the_torque_the_clutches_fight_with() {
    assert_eq!(tie_up_nm(-30.0, 50.0), 30.0);
    assert_eq!(tie_up_nm(80.0, -20.0), 20.0);
    assert_eq!(tie_up_nm(40.0, 60.0), 0.0, "both drive: no fight");
    assert_eq!(tie_up_nm(-40.0, -60.0), 0.0);
}
