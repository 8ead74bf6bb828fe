//! The bench's meaning of the DBC frames (`dct_messages`): the plant, the driver and the
//! bench's state into BENCH frames, the TCU's status frame into what the bench reports.

use serde::{Deserialize, Serialize};

use dct_messages as msg;
use dct_messages::meaning::{bar_from_brake, km_h_from_m_s, pct_from_fraction, rpm_from_rad_s};
use dct_messages::{BusMessage, Gear, SyncState};
use dct_model::driveline::{SynchroTick, CL1, CL2, D, F};
use dct_model::synchro::SyncState as PlantSyncState;
use dct_model::DriveLineOutputs;
use dct_scenario::DriverSample;
use dct_signals::Frame;
use dct_tcu::controller::faults;
use dct_tcu::ShiftPhase;

pub use dct_messages::BenchState;

/// Brake pedal (0..1) above which the brake switch reads "Pressed".
pub const BRAKE_SWITCH_THRESHOLD: f64 = 0.02;

/// What the bench says about itself in `BENCH_Status`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BenchStatus {
    pub sim_time_s: f64,
    /// Deadline misses of the simulation thread since start (saturates in the frame).
    pub deadline_misses: u64,
    pub state: BenchState,
}

impl BenchStatus {
    pub fn message(&self) -> msg::BenchStatus {
        let most = msg::BenchStatus::DEADLINE_MISSES.layout.max;
        msg::BenchStatus {
            bench_state: self.state,
            // The DBC range of SimTime is its wrap-free span; past it the value is clamped.
            sim_time_s: self.sim_time_s,
            // Saturates at the signal's maximum, as the DBC says.
            deadline_misses: (self.deadline_misses as f64).min(most),
        }
    }
}

/// Fault flags of `TCU_Status`, in DBC bit order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StatusFaults {
    pub clutch1: bool,
    pub clutch2: bool,
    pub sync_odd: bool,
    pub sync_even: bool,
    pub sensor: bool,
    /// The TCU's receive supervision of the bench's frames failed (timeout or E2E).
    pub bus_rx: bool,
    pub over_temp: bool,
    pub internal: bool,
}

impl StatusFaults {
    pub fn any(&self) -> bool {
        *self != Self::default()
    }

    /// The reference TCU's fault bits (`controller::faults`) these flags stand for. Lossy:
    /// the status frame says which actuator is affected, not why.
    pub fn to_tcu_bits(&self) -> u8 {
        let mut bits = 0;
        if self.sync_odd || self.sync_even {
            bits |= faults::PRESELECT_TIMEOUT;
        }
        if self.clutch1 || self.clutch2 {
            bits |= faults::INERTIA_TIMEOUT;
        }
        if self.internal {
            bits |= faults::REVERSE_UNAVAILABLE;
        }
        if self.bus_rx {
            bits |= faults::BENCH_SILENT;
        }
        if self.sensor {
            bits |= faults::INPUT_IMPLAUSIBLE;
        }
        bits
    }
}

/// `TCU_Status` as the bench reads it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TcuStatus {
    pub current_gear: u8,
    pub target_gear: u8,
    pub phase: ShiftPhase,
    pub faults: StatusFaults,
}

impl From<&msg::TcuStatus> for TcuStatus {
    fn from(m: &msg::TcuStatus) -> Self {
        Self {
            current_gear: m.tcu_current_gear.number(),
            target_gear: m.tcu_target_gear.number(),
            phase: m.tcu_shift_phase.into(),
            faults: StatusFaults {
                clutch1: m.tcu_fault_clutch1,
                clutch2: m.tcu_fault_clutch2,
                sync_odd: m.tcu_fault_sync_odd,
                sync_even: m.tcu_fault_sync_even,
                sensor: m.tcu_fault_sensor,
                bus_rx: m.tcu_fault_bus_rx,
                over_temp: m.tcu_fault_over_temp,
                internal: m.tcu_fault_internal,
            },
        }
    }
}

/// The plant's synchroniser as `BENCH_SyncFb` reports it: a refused command reads Fault.
fn sync_state(s: &SynchroTick) -> SyncState {
    if s.command_rejected {
        return SyncState::Fault;
    }
    match s.state {
        PlantSyncState::Neutral => SyncState::Neutral,
        PlantSyncState::Synchronising => SyncState::Synchronising,
        PlantSyncState::Engaged => SyncState::Engaged,
        PlantSyncState::Releasing => SyncState::Releasing,
    }
}

/// The BENCH message a payload of the transmit schedule is for, from the plant's outputs,
/// the driver and the bench's status.
pub fn bench_message(
    frame: &Frame,
    plant: &DriveLineOutputs,
    driver: &DriverSample,
    status: &BenchStatus,
) -> Option<BusMessage> {
    let [odd, even] = &plant.synchro;
    let m = match (frame.id, frame.extended) {
        (msg::BenchClutchFb::ID, msg::BenchClutchFb::EXTENDED) => {
            BusMessage::BenchClutchFb(msg::BenchClutchFb {
                clutch1_force_actual_n: plant.clutch[0].clamp_force_n,
                clutch2_force_actual_n: plant.clutch[1].clamp_force_n,
            })
        }
        (msg::BenchTransSpeeds::ID, msg::BenchTransSpeeds::EXTENDED) => {
            BusMessage::BenchTransSpeeds(msg::BenchTransSpeeds {
                input_shaft_odd_speed_rpm: rpm_from_rad_s(plant.speed_rad_s[CL1]),
                input_shaft_even_speed_rpm: rpm_from_rad_s(plant.speed_rad_s[CL2]),
                output_shaft_speed_rpm: rpm_from_rad_s(plant.speed_rad_s[D]),
            })
        }
        (msg::BenchSyncFb::ID, msg::BenchSyncFb::EXTENDED) => {
            BusMessage::BenchSyncFb(msg::BenchSyncFb {
                fork_pos_odd_mm: odd.fork_position_mm,
                fork_pos_even_mm: even.fork_position_mm,
                sync_state_odd: sync_state(odd),
                sync_state_even: sync_state(even),
                engaged_gear_odd: Gear::from_number(odd.engaged_gear),
                engaged_gear_even: Gear::from_number(even.engaged_gear),
            })
        }
        (msg::BenchEngine::ID, msg::BenchEngine::EXTENDED) => {
            BusMessage::BenchEngine(msg::BenchEngine {
                engine_speed_rpm: rpm_from_rad_s(plant.speed_rad_s[F]),
                engine_torque_actual_nm: plant.engine_mean_torque_nm,
                pedal_position_pct: pct_from_fraction(driver.pedal),
            })
        }
        (msg::BenchDriver::ID, msg::BenchDriver::EXTENDED) => {
            BusMessage::BenchDriver(msg::BenchDriver {
                selector_lever: driver.lever.into(),
                paddle_up: driver.paddle_up,
                paddle_down: driver.paddle_down,
                brake_switch: driver.brake > BRAKE_SWITCH_THRESHOLD,
                brake_pressure_bar: bar_from_brake(driver.brake),
            })
        }
        (msg::BenchVehicle::ID, msg::BenchVehicle::EXTENDED) => {
            BusMessage::BenchVehicle(msg::BenchVehicle {
                vehicle_speed_km_h: km_h_from_m_s(plant.vehicle_speed_m_s),
                oil_temperature_degc: plant.oil_temperature_c,
            })
        }
        (msg::BenchStatus::ID, msg::BenchStatus::EXTENDED) => {
            BusMessage::BenchStatus(status.message())
        }
        _ => return None,
    };
    Some(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dct_tcu::DriverLever;

    fn sent(frame_of: (u32, bool), plant: &DriveLineOutputs, d: &DriverSample) -> BusMessage {
        let frame = Frame {
            id: frame_of.0,
            extended: frame_of.1,
            ..Frame::default()
        };
        let status = BenchStatus {
            sim_time_s: 1.5,
            deadline_misses: u64::MAX,
            state: BenchState::Running,
        };
        let m = bench_message(&frame, plant, d, &status).expect("a BENCH message");
        BusMessage::decode(&m.encode(1)).expect("decodes").value
    }

    #[test]
    fn a_releasing_or_refused_synchroniser_is_reported_as_such() {
        let mut plant = DriveLineOutputs::default();
        plant.synchro[0].state = PlantSyncState::Releasing;
        plant.synchro[0].engaged_gear = 3;
        plant.synchro[1].state = PlantSyncState::Engaged;
        plant.synchro[1].command_rejected = true;
        let key = (msg::BenchSyncFb::ID, msg::BenchSyncFb::EXTENDED);
        let BusMessage::BenchSyncFb(fb) = sent(key, &plant, &DriverSample::default()) else {
            panic!("not BENCH_SyncFb");
        };
        assert_eq!(fb.sync_state_odd, SyncState::Releasing);
        assert_eq!(fb.engaged_gear_odd, Gear::Gear3);
        assert_eq!(fb.sync_state_even, SyncState::Fault);
    }

    #[test]
    fn the_driver_and_the_status_go_out_in_the_dbc_units() {
        let d = DriverSample {
            pedal: 0.25,
            brake: 0.5,
            lever: DriverLever::Manual,
            paddle_up: true,
            paddle_down: false,
            target_km_h: None,
        };
        let plant = DriveLineOutputs::default();
        let key = (msg::BenchDriver::ID, msg::BenchDriver::EXTENDED);
        let BusMessage::BenchDriver(m) = sent(key, &plant, &d) else {
            panic!("not BENCH_Driver");
        };
        assert_eq!(m.selector_lever, dct_messages::SelectorLever::M);
        assert!(m.paddle_up && !m.paddle_down && m.brake_switch);
        assert_eq!(m.brake_pressure_bar, 60.0);
        let key = (msg::BenchStatus::ID, msg::BenchStatus::EXTENDED);
        let BusMessage::BenchStatus(s) = sent(key, &plant, &d) else {
            panic!("not BENCH_Status");
        };
        // Saturated at the signal's maximum, not clamped and flagged.
        assert_eq!(s.deadline_misses, 65535.0);
        assert_eq!((s.bench_state, s.sim_time_s), (BenchState::Running, 1.5));
        assert!(bench_message(&Frame::default(), &plant, &d, &BenchStatus::default()).is_none());
    }
}
