//! What the generator makes of `tests/fixtures/next.dbc`: the cases the bench's DBC does
//! not have yet (event-sent messages without a cycle time, a 40-bit time signal, network
//! attributes, Motorola, signed value tables, extended and CAN FD frames, a signal added
//! to a message), encoded and decoded by the generated code.

use crate::fixture::*;
use crate::{Message, SendType};

#[test]
fn event_messages_have_no_cycle_time_and_keep_their_send_type() {
    assert_eq!(SimSync::CYCLE_TIME_MS, None);
    assert_eq!(SimSync::SEND_TYPE, SendType::Other("Spontaneous"));
    assert!(!SimSync::META.is_periodic());
    assert_eq!(EcuDone::CYCLE_TIME_MS, None);
    assert_eq!(EcuDone::E2E_DATA_ID, None);
    assert_eq!(EcuExt::SEND_TYPE, SendType::Other("NoMsgSendType"));
    assert_eq!(SimState::CYCLE_TIME_MS, Some(10));
    assert!(SimState::META.is_periodic());
}

#[test]
fn network_attributes_come_through_with_defaults() {
    assert_eq!(network::STEP_LENGTH_US, 1000);
    // Not set by a BA_: the BA_DEF_DEF_ default.
    assert_eq!(network::BUS_TYPE, "CAN FD");
    assert_eq!(network::RATIO, 1.5);
    assert_eq!(LAYER.network.len(), 3);
}

#[test]
fn a_40_bit_microsecond_time_and_a_step_counter_round_trip_exactly() {
    let sync = SimSync {
        step: 4095.0,
        time_us: 1_099_511_627_775.0,
    };
    let d = SimSync::decode(&sync.encode(11)).expect("valid frame");
    assert_eq!((d.value, d.counter, d.clamped), (sync, Some(11), 0));
    let echo = EcuDone { step_echo: 17.0 };
    let d = EcuDone::decode(&echo.encode(0)).expect("valid frame");
    assert_eq!((d.value, d.counter), (echo, None));
}

#[test]
fn motorola_signed_tables_and_the_added_signal_round_trip() {
    let s = SimState {
        mode: Mode::Releasing,
        enabled: true,
        speed_rpm: -1234.5,
        temperature_degc: -40.0,
        pressure_bar: 0.5,
        level: Level::Min,
        added_pct: 42.5,
    };
    let frame = s.encode(5);
    // Level -8 in a signed 4-bit field: raw 0b1000 in the low nibble of byte 6.
    assert_eq!(frame.data[6] & 0x0F, 0x08);
    let d = SimState::decode(&frame).expect("valid frame");
    assert_eq!((d.value, d.clamped, d.invalid), (s, 0, false));
    assert_eq!(Level::from_raw(-8), Some(Level::Min));
}

#[test]
fn extended_and_fd_frames_carry_their_flags() {
    let f = EcuExt { phase: Phase::Go }.encode(0);
    assert!(f.extended && !f.fd);
    assert_eq!(f.id, 0x200);
    let f = SimWide { far_s: 1234.567 }.encode(2);
    assert!(f.fd && !f.extended);
    assert_eq!(f.len, 12);
    let d = SimWide::decode(&f).expect("valid FD frame");
    assert_eq!(d.value.far_s, 1234.567);
    // Twice the same DBC name in a table: the second gets its raw value appended.
    assert_eq!(Phase::Reserved2.name(), "Reserved");
    assert_eq!(Phase::Reserved2.raw(), 2);
}

#[test]
fn raw_values_outside_a_table_make_the_frame_invalid() {
    let mut f = EcuExt { phase: Phase::Go }.encode(0);
    f.data[0] = 9; // Phase 9: not in the table.
    let d = EcuExt::decode(&f).expect("no E2E on this message");
    assert!(d.invalid);
    assert_eq!(d.usable(&mut 0), None);
}
