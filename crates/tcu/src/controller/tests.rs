use super::*;

fn cfg(strategy: ShiftStrategy) -> TcuConfig {
    let mut c: TcuConfig =
        toml::from_str(include_str!("../../../../bench-configs/tcu_reference.toml"))
            .expect("shipped calibration parses");
    c.strategy = strategy;
    c
}

/// A driver at full pedal in 1st, engine at `rpm`, both shafts' feedback as given.
fn inputs(t: f64, rpm: f64, engaged: [u8; 2]) -> TcuInputs {
    let w = rpm * RPM;
    TcuInputs {
        time_s: t,
        engine_speed_rad_s: w,
        engine_torque_nm: 180.0,
        pedal: 1.0,
        input_shaft_speed_rad_s: [w, 0.0],
        output_speed_rad_s: w / 3.5,
        vehicle_speed_m_s: 10.0,
        sync: engaged.map(|g| SyncFeedback {
            engaged_gear: g,
            synchronising: false,
        }),
        lever: DriverLever::Drive,
        ..TcuInputs::default()
    }
}

fn launch_and_lock(tcu: &mut Tcu, engaged: [u8; 2]) {
    // Below the light-pedal upshift speed, so the TCU starts in 1st.
    tcu.step(&inputs(0.0, 1500.0, engaged));
    let out = *tcu.step(&inputs(0.01, 1500.0, engaged));
    assert_eq!(
        out.phase,
        ShiftPhase::Running,
        "slip below the lock threshold ends the launch"
    );
}

#[test]
fn strategy_a_keeps_the_idle_shaft_in_neutral_until_just_before_the_upshift() {
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectBeforeShift));
    launch_and_lock(&mut tcu, [1, 0]);
    let out = *tcu.step(&inputs(0.02, 2500.0, [1, 0]));
    assert_eq!(
        out.sync[1].target_gear, 0,
        "even shaft neutral while running in 1st"
    );
    // At the upshift speed: pre-select 2nd, and only cross once it is engaged.
    let out = *tcu.step(&inputs(0.03, 3960.0, [1, 0]));
    assert_eq!(
        (out.phase, out.sync[1].target_gear),
        (ShiftPhase::Preselect, 2)
    );
    let out = *tcu.step(&inputs(0.04, 3960.0, [1, 2]));
    assert_eq!(out.phase, ShiftPhase::Crossing);
}

#[test]
fn strategy_a_lead_is_taken_per_upshift() {
    // Engine ramping at 2000 rpm/s in 1st towards the 3950 rpm upshift: when does the TCU
    // leave Running? The lead of the 1-2 upshift (entry 0) decides, not the others.
    let leave_running = |lead: [f64; 5]| {
        let mut c = cfg(ShiftStrategy::PreselectBeforeShift);
        c.preselect_lead_s = lead.to_vec();
        let mut tcu = Tcu::new(c);
        launch_and_lock(&mut tcu, [1, 0]);
        (0..2000)
            .map(|k| 0.02 + f64::from(k) * 1e-3)
            .find(|&t| {
                let rpm = 1500.0 + 2000.0 * (t - 0.01);
                tcu.step(&inputs(t, rpm, [1, 0])).phase != ShiftPhase::Running
            })
            .expect("the upshift comes")
    };
    let late = leave_running([0.0, 0.8, 0.8, 0.8, 0.8]);
    let early = leave_running([0.3, 0.0, 0.0, 0.0, 0.0]);
    // At 3950 rpm without lead (1.235 s); about 0.3 s before it with.
    assert!((late - 1.235).abs() < 0.002, "no 1-2 lead: {late}");
    assert!(
        late - early > 0.15 && late - early <= 0.3 + 1e-9,
        "0.3 s lead: {early} vs {late}"
    );
}

#[test]
fn strategy_b_preselects_the_next_gear_while_running() {
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectAfterEngagement));
    launch_and_lock(&mut tcu, [1, 2]);
    let out = *tcu.step(&inputs(0.02, 2500.0, [1, 2]));
    assert_eq!(
        out.sync[1].target_gear, 2,
        "2nd held pre-selected on the even shaft"
    );
    let out = *tcu.step(&inputs(0.03, 3960.0, [1, 2]));
    assert_eq!(
        out.phase,
        ShiftPhase::Crossing,
        "already pre-selected: straight to the crossing"
    );
}

#[test]
fn crossing_hands_the_torque_over_without_tie_up() {
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectAfterEngagement));
    launch_and_lock(&mut tcu, [1, 2]);
    tcu.step(&inputs(1.0, 3960.0, [1, 2]));
    let mid = *tcu.step(&inputs(1.15, 3960.0, [1, 2]));
    assert!(
        mid.clutch_force_cmd_n[0] > 0.0 && mid.clutch_force_cmd_n[1] > 0.0,
        "both clutches carry torque mid-crossing"
    );
    let per_n = tcu.config().clutch_torque_per_n_nm;
    let total = (mid.clutch_force_cmd_n[0] / tcu.config().crossing_hold_margin
        + mid.clutch_force_cmd_n[1])
        * per_n;
    assert!(
        (total - 180.0).abs() < 5.0,
        "the shares add up to the engine torque: {total}"
    );
    let end = *tcu.step(&inputs(1.31, 3960.0, [1, 2]));
    assert_eq!(end.phase, ShiftPhase::Inertia);
    assert_eq!(
        end.clutch_force_cmd_n[0], 0.0,
        "off-going clutch open after the crossing"
    );
}

#[test]
fn safe_state_and_implausible_inputs_open_everything() {
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectBeforeShift));
    launch_and_lock(&mut tcu, [1, 0]);
    tcu.enter_safe_state();
    let out = *tcu.step(&inputs(0.1, 3000.0, [1, 0]));
    assert_eq!(out.phase, ShiftPhase::Safe);
    assert_eq!(out.clutch_force_cmd_n, [0.0, 0.0]);
    assert!(out.sync.iter().all(|s| s.target_gear == 0) && out.torque_reduction_nm == 0.0);
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectBeforeShift));
    let out = *tcu.step(&inputs(0.0, f64::NAN, [1, 0]));
    assert_eq!(out.phase, ShiftPhase::Safe);
    assert_ne!(out.faults & faults::INPUT_IMPLAUSIBLE, 0);
}

#[test]
fn top_gear_running_never_reads_past_the_shift_schedule() {
    for strategy in [
        ShiftStrategy::PreselectBeforeShift,
        ShiftStrategy::PreselectAfterEngagement,
    ] {
        let mut tcu = Tcu::new(cfg(strategy));
        // Rolling fast from neutral: the TCU picks 6th, then runs at high engine speed.
        let mut i = inputs(0.0, 6000.0, [5, 6]);
        i.output_speed_rad_s = 6000.0 * RPM / 0.675676;
        i.input_shaft_speed_rad_s = [0.0, 6000.0 * RPM];
        for k in 0..50 {
            i.time_s = f64::from(k) * 0.01;
            let out = *tcu.step(&i);
            assert!(out.current_gear <= 6);
        }
        assert_eq!(tcu.step(&i).current_gear, 6, "{strategy:?}");
    }
}

#[test]
fn reverse_is_refused_and_paddles_shift_in_manual() {
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectAfterEngagement));
    let mut i = inputs(0.0, 2000.0, [1, 2]);
    i.lever = DriverLever::Reverse;
    let out = *tcu.step(&i);
    assert_eq!(out.phase, ShiftPhase::Neutral);
    assert_ne!(out.faults & faults::REVERSE_UNAVAILABLE, 0);
    let mut tcu = Tcu::new(cfg(ShiftStrategy::PreselectAfterEngagement));
    launch_and_lock(&mut tcu, [1, 2]);
    let mut i = inputs(0.02, 2500.0, [1, 2]);
    i.lever = DriverLever::Manual;
    assert_eq!(
        tcu.step(&i).phase,
        ShiftPhase::Running,
        "manual: no automatic upshift"
    );
    i.time_s = 0.03;
    i.paddle_up = true;
    let out = *tcu.step(&i);
    assert_eq!((out.phase, out.target_gear), (ShiftPhase::Crossing, 2));
}
