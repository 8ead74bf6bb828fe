//! The TCU's meaning of the DBC frames (`dct_messages`): the bench's frames into the
//! logic's inputs, the logic's outputs into the TCU's frames, and the conversions between
//! the logic's enums and the DBC's value tables.

use dct_messages::meaning::{brake_from_bar, fraction_from_pct, m_s_from_km_h, rad_s_from_rpm};
use dct_messages::{
    BenchClutchFb, BenchDriver, BenchEngine, BenchStatus, BenchSyncFb, BenchTransSpeeds,
    BenchVehicle, BusMessage, Gear, SelectorLever, SyncState, TcuClutchCmd, TcuEngineTorqueReq,
    TcuShiftPhase, TcuStatus, TcuSyncCmd,
};
use dct_signals::Frame;

use crate::controller::{DriverLever, ShiftPhase, SyncFeedback, TcuInputs, TcuOutputs};

/// The bench's messages, in the order of the bits of `CanTcu::seen`.
pub const BENCH_MESSAGES: [(u32, bool); 7] = [
    (BenchClutchFb::ID, BenchClutchFb::EXTENDED),
    (BenchTransSpeeds::ID, BenchTransSpeeds::EXTENDED),
    (BenchSyncFb::ID, BenchSyncFb::EXTENDED),
    (BenchEngine::ID, BenchEngine::EXTENDED),
    (BenchDriver::ID, BenchDriver::EXTENDED),
    (BenchVehicle::ID, BenchVehicle::EXTENDED),
    (BenchStatus::ID, BenchStatus::EXTENDED),
];

/// The bit of a bench message; `None` for any other frame.
pub fn bench_bit(frame: &Frame) -> Option<u8> {
    BENCH_MESSAGES
        .iter()
        .position(|&k| k == (frame.id, frame.extended))
        .map(|i| 1 << i)
}

fn sync_feedback(gear: Gear, state: SyncState) -> SyncFeedback {
    SyncFeedback {
        engaged_gear: gear.number(),
        // Releasing, engaged, neutral and fault all mean "not synchronising".
        synchronising: state == SyncState::Synchronising,
    }
}

/// Applies a bench frame (already accepted by the supervisor) to the inputs; `false` for
/// an invalid frame, which changes nothing. Clamped values are counted in `clamped`.
pub fn apply(
    frame: &Frame,
    i: &mut TcuInputs,
    bench_status: &mut Option<BenchStatus>,
    clamped: &mut u64,
) -> bool {
    let Some(msg) = BusMessage::decode(frame)
        .ok()
        .and_then(|d| d.usable(clamped))
    else {
        return false;
    };
    match msg {
        BusMessage::BenchClutchFb(m) => {
            i.clutch_force_n = [m.clutch1_force_actual_n, m.clutch2_force_actual_n];
        }
        BusMessage::BenchTransSpeeds(m) => {
            i.input_shaft_speed_rad_s = [
                rad_s_from_rpm(m.input_shaft_odd_speed_rpm),
                rad_s_from_rpm(m.input_shaft_even_speed_rpm),
            ];
            i.output_speed_rad_s = rad_s_from_rpm(m.output_shaft_speed_rpm);
        }
        BusMessage::BenchSyncFb(m) => {
            i.sync = [
                sync_feedback(m.engaged_gear_odd, m.sync_state_odd),
                sync_feedback(m.engaged_gear_even, m.sync_state_even),
            ];
        }
        BusMessage::BenchEngine(m) => {
            i.engine_speed_rad_s = rad_s_from_rpm(m.engine_speed_rpm);
            i.engine_torque_nm = m.engine_torque_actual_nm;
            i.pedal = fraction_from_pct(m.pedal_position_pct);
        }
        BusMessage::BenchDriver(m) => {
            i.lever = m.selector_lever.into();
            i.paddle_up = m.paddle_up;
            i.paddle_down = m.paddle_down;
            i.brake = brake_from_bar(m.brake_pressure_bar);
        }
        BusMessage::BenchVehicle(m) => i.vehicle_speed_m_s = m_s_from_km_h(m.vehicle_speed_km_h),
        BusMessage::BenchStatus(m) => *bench_status = Some(m),
        // Not a bench message: filtered out by `bench_bit` before.
        _ => return false,
    }
    true
}

/// The `TCU_Status` for the outputs `out`, with the fault flags of `flags`.
pub fn status(out: &TcuOutputs, flags: &TcuStatus) -> TcuStatus {
    TcuStatus {
        tcu_current_gear: Gear::from_number(out.current_gear),
        tcu_target_gear: Gear::from_number(out.target_gear),
        tcu_shift_phase: out.phase.into(),
        ..*flags
    }
}

/// The TCU message a payload of the transmit schedule is for, filled from the outputs.
pub fn tcu_message(frame: &Frame, out: &TcuOutputs, flags: &TcuStatus) -> Option<BusMessage> {
    let msg = match (frame.id, frame.extended) {
        (TcuClutchCmd::ID, TcuClutchCmd::EXTENDED) => BusMessage::TcuClutchCmd(TcuClutchCmd {
            clutch1_force_target_n: out.clutch_force_cmd_n[0],
            clutch2_force_target_n: out.clutch_force_cmd_n[1],
        }),
        (TcuSyncCmd::ID, TcuSyncCmd::EXTENDED) => BusMessage::TcuSyncCmd(TcuSyncCmd {
            sync_odd_target_gear: Gear::from_number(out.sync[0].target_gear),
            sync_odd_fork_force_n: out.sync[0].fork_force_n,
            sync_even_target_gear: Gear::from_number(out.sync[1].target_gear),
            sync_even_fork_force_n: out.sync[1].fork_force_n,
        }),
        (TcuEngineTorqueReq::ID, TcuEngineTorqueReq::EXTENDED) => {
            // Active exactly when a reduction is asked for; none is sent otherwise.
            let active = out.torque_reduction_nm > 0.0;
            BusMessage::TcuEngineTorqueReq(TcuEngineTorqueReq {
                torque_intervention_active: active,
                torque_reduction_req_nm: if active { out.torque_reduction_nm } else { 0.0 },
            })
        }
        (TcuStatus::ID, TcuStatus::EXTENDED) => BusMessage::TcuStatus(status(out, flags)),
        _ => return None,
    };
    Some(msg)
}

impl From<ShiftPhase> for TcuShiftPhase {
    fn from(p: ShiftPhase) -> Self {
        match p {
            ShiftPhase::Neutral => TcuShiftPhase::Neutral,
            ShiftPhase::Launch => TcuShiftPhase::Launch,
            ShiftPhase::Running => TcuShiftPhase::Running,
            ShiftPhase::Preselect => TcuShiftPhase::Preselect,
            ShiftPhase::Crossing => TcuShiftPhase::Crossing,
            ShiftPhase::Inertia => TcuShiftPhase::Inertia,
            ShiftPhase::Safe => TcuShiftPhase::Safe,
        }
    }
}

impl From<TcuShiftPhase> for ShiftPhase {
    fn from(p: TcuShiftPhase) -> Self {
        match p {
            TcuShiftPhase::Neutral => ShiftPhase::Neutral,
            TcuShiftPhase::Launch => ShiftPhase::Launch,
            TcuShiftPhase::Running => ShiftPhase::Running,
            TcuShiftPhase::Preselect => ShiftPhase::Preselect,
            TcuShiftPhase::Crossing => ShiftPhase::Crossing,
            TcuShiftPhase::Inertia => ShiftPhase::Inertia,
            TcuShiftPhase::Safe => ShiftPhase::Safe,
        }
    }
}

impl From<DriverLever> for SelectorLever {
    fn from(l: DriverLever) -> Self {
        match l {
            DriverLever::Park => SelectorLever::P,
            DriverLever::Reverse => SelectorLever::R,
            DriverLever::Neutral => SelectorLever::N,
            DriverLever::Drive => SelectorLever::D,
            DriverLever::Manual => SelectorLever::M,
        }
    }
}

impl From<SelectorLever> for DriverLever {
    fn from(l: SelectorLever) -> Self {
        match l {
            SelectorLever::P => DriverLever::Park,
            SelectorLever::R => DriverLever::Reverse,
            SelectorLever::N => DriverLever::Neutral,
            SelectorLever::D => DriverLever::Drive,
            SelectorLever::M => DriverLever::Manual,
        }
    }
}
