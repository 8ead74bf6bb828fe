//! Every message of the bench DBC encodes and decodes: property tests over the real file.

use dct_signals::{Codec, DecodeError, MessageHandle, Range, SignalHandle};
use proptest::prelude::*;

fn codec() -> Codec {
    match Codec::embedded() {
        Ok(c) => c,
        Err(e) => panic!("embedded DBC does not load: {e}"),
    }
}

/// Value signals of a message (everything but the E2E counter and CRC).
fn value_signals(codec: &Codec, msg: MessageHandle) -> Vec<SignalHandle> {
    let m = codec.message_ref(msg).expect("handle from this codec");
    let e2e = m.def().e2e;
    m.signals()
        .map(|(h, _)| h)
        .filter(|h| e2e.is_none_or(|e| *h != e.counter && *h != e.crc))
        .collect()
}

/// The virtual-time step protocol's frames: event-sent, the only ones without a cycle time.
const STEP_PROTOCOL: [&str; 2] = ["BENCH_TimeSync", "TCU_StepDone"];

#[test]
fn the_dbc_has_the_bench_frames_and_the_step_protocol() {
    let codec = codec();
    assert_eq!(codec.nodes(), ["BENCH", "TCU"]);
    for m in codec.messages() {
        let d = m.def();
        if STEP_PROTOCOL.contains(&d.name.as_str()) {
            assert!(d.cycle_time_ms.is_none(), "{} is event-sent", d.name);
            assert_eq!(
                d.send_type,
                dct_signals::SendType::Other("Spontaneous".into()),
                "{}",
                d.name
            );
        } else {
            assert!(d.cycle_time_ms.is_some(), "{} has no cycle time", d.name);
            assert_eq!(d.send_type, dct_signals::SendType::Cyclic, "{}", d.name);
        }
        assert!(d.e2e.is_some(), "{} is not E2E protected", d.name);
        assert!(d.transmitter.is_some(), "{} has no transmitter", d.name);
    }
    // Lowest priority (highest identifiers): a step frame never overtakes one queued before it.
    let max_id = |node: &str| codec.messages_sent_by(node).map(|m| m.def().id).max();
    assert_eq!(
        max_id("BENCH"),
        codec.message("BENCH_TimeSync").ok().map(|m| m.def().id)
    );
    assert_eq!(
        max_id("TCU"),
        codec.message("TCU_StepDone").ok().map(|m| m.def().id)
    );
    // Clutch commands fast, status slow.
    let cycle = |n: &str| codec.message(n).map(|m| m.def().cycle_time_ms);
    assert!(cycle("TCU_ClutchCmd").unwrap().unwrap() <= 5);
    assert!(cycle("TCU_Status").unwrap().unwrap() >= 10);
    // Enumerations come from the value tables.
    let lever = codec
        .message("BENCH_Driver")
        .unwrap()
        .signal("SelectorLever")
        .unwrap();
    for (name, raw) in [("P", 0.0), ("R", 1.0), ("N", 2.0), ("D", 3.0), ("M", 4.0)] {
        assert_eq!(codec.enum_value(lever, name), Ok(raw));
    }
    assert!(codec.enum_value(lever, "X").is_err());
}

fn message_strategy() -> impl Strategy<Value = (usize, Vec<f64>, u8)> {
    let n = codec().len();
    (0..n, prop::collection::vec(0.0f64..=1.0, 16), 0u8..16)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Any in-range value of every signal survives encode + seal + decode within one LSB,
    /// and the alive counter comes back.
    #[test]
    fn every_message_round_trips((index, fractions, counter) in message_strategy()) {
        let codec = codec();
        let msg = codec.messages().nth(index).unwrap().handle();
        let signals = value_signals(&codec, msg);
        let mut payload = codec.payload(msg);
        let mut sent = Vec::new();
        for (sig, frac) in signals.iter().zip(fractions.iter().cycle()) {
            let def = codec.signal_def(*sig).unwrap();
            let value = def.min + frac * (def.max - def.min);
            prop_assert_eq!(codec.set(&mut payload, *sig, value), Range::InRange);
            sent.push((*sig, value));
        }
        prop_assert_eq!(payload.flagged(), 0);
        let frame = codec.seal(&payload, counter);
        let rx = codec.decode(&frame);
        prop_assert!(rx.is_ok(), "decode failed: {:?}", rx);
        let rx = rx.unwrap();
        prop_assert_eq!(rx.msg, msg);
        prop_assert_eq!(rx.counter, Some(counter));
        for (sig, value) in sent {
            let def = codec.signal_def(sig).unwrap();
            let got = codec.get(frame.data(), sig);
            prop_assert!((got - value).abs() <= def.lsb() * 0.5 + 1e-9 * value.abs().max(1.0),
                "{}: sent {}, got {}, lsb {}", def.name, value, got, def.lsb());
        }
    }

    /// Out-of-range values are clamped to the nearest limit and flagged, never wrapped.
    #[test]
    fn out_of_range_is_clamped_and_flagged((index, fractions, _c) in message_strategy(),
                                           excess in 1e-3f64..1e9, below in any::<bool>()) {
        let codec = codec();
        let msg = codec.messages().nth(index).unwrap().handle();
        for (sig, _) in value_signals(&codec, msg).into_iter().zip(fractions) {
            let def = codec.signal_def(sig).unwrap().clone();
            let span = (def.max - def.min).max(def.lsb());
            let (value, limit) = if below {
                (def.min - excess * span, def.min)
            } else {
                (def.max + excess * span, def.max)
            };
            let mut payload = codec.payload(msg);
            prop_assert_eq!(codec.set(&mut payload, sig, value), Range::Clamped);
            prop_assert_eq!(payload.flagged(), 1);
            let got = codec.get(payload.data(), sig);
            prop_assert!((got - limit).abs() <= def.lsb() * 0.5 + 1e-9,
                "{}: limit {}, got {}", def.name, limit, got);
        }
    }

    /// CRC-8 catches every single-bit error: flipping any bit of a sealed frame makes
    /// the receiver reject it.
    #[test]
    fn any_single_bit_flip_is_caught(index in 0usize..11, bit in 0usize..64, counter in 0u8..16) {
        let codec = codec();
        let msg = codec.messages().nth(index % codec.len()).unwrap().handle();
        let mut frame = codec.seal(&codec.payload(msg), counter);
        frame.data[bit / 8] ^= 1 << (bit % 8);
        let rejected = matches!(codec.decode(&frame), Err(DecodeError::BadCrc { .. }));
        prop_assert!(rejected, "bit {} flip not caught", bit);
    }
}

#[test]
fn nan_and_foreign_handles_are_flagged() {
    let codec = codec();
    let cmd = codec.message("TCU_ClutchCmd").unwrap();
    let force = cmd.signal("Clutch1ForceTarget").unwrap();
    let other = codec.message("BENCH_Engine").unwrap();
    let mut payload = codec.payload(other.handle());
    assert_eq!(codec.set(&mut payload, force, 10.0), Range::BadHandle);
    assert_eq!(payload.data(), [0u8; 8]);
    let mut payload = codec.payload(cmd.handle());
    assert_eq!(codec.set(&mut payload, force, f64::NAN), Range::NotANumber);
    assert_eq!(codec.get(payload.data(), force), 0.0);
    assert_eq!(
        codec.set(&mut payload, force, f64::INFINITY),
        Range::Clamped
    );
    assert_eq!(codec.get(payload.data(), force), 12000.0);
}

#[test]
fn rejected_frames_are_classified() {
    let codec = codec();
    let msg = codec.message("BENCH_Engine").unwrap().handle();
    let good = codec.seal(&codec.payload(msg), 3);
    assert!(codec.decode(&good).is_ok());

    let mut unknown = good;
    unknown.id = 0x7FF;
    assert!(matches!(
        codec.decode(&unknown),
        Err(DecodeError::UnknownId { id: 0x7FF, .. })
    ));
    let mut extended = good;
    extended.extended = true;
    assert!(matches!(
        codec.decode(&extended),
        Err(DecodeError::UnknownId { .. })
    ));
    let mut short = good;
    short.len = 7;
    assert!(matches!(
        codec.decode(&short),
        Err(DecodeError::WrongLength {
            expected: 8,
            got: 7,
            ..
        })
    ));
    let mut stats = dct_signals::DecodeStats::default();
    for f in [good, unknown, short, extended] {
        stats.record(&codec.decode(&f));
    }
    assert_eq!(
        (stats.accepted, stats.unknown_id, stats.wrong_length),
        (1, 2, 1)
    );
}

/// A frame the TCU sends, encoded by hand from the DBC's definition (start 16, 16 bits,
/// 0.25 N): checks the codec against an independent reading of the file.
#[test]
fn layout_matches_the_dbc_text() {
    let codec = codec();
    let cmd = codec.message("TCU_ClutchCmd").unwrap();
    let c1 = cmd.signal("Clutch1ForceTarget").unwrap();
    let c2 = cmd.signal("Clutch2ForceTarget").unwrap();
    let mut p = codec.payload(cmd.handle());
    let _ = codec.set(&mut p, c1, 1000.25);
    let _ = codec.set(&mut p, c2, 12000.0);
    let frame = codec.seal(&p, 3);
    // 1000.25 / 0.25 = 4001 = 0x0FA1; 12000 / 0.25 = 48000 = 0xBB80; counter 3 in bits 8..11.
    assert_eq!(
        frame.data()[1..],
        [0x03, 0xA1, 0x0F, 0x80, 0xBB, 0x00, 0x00]
    );
    let crc = dct_signals::crc::crc8_j1850(&[0x00, 0x11, 0x03, 0xA1, 0x0F, 0x80, 0xBB, 0, 0]);
    assert_eq!(frame.data()[0], crc);
}
