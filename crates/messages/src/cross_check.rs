//! The generated layer against the runtime `dct_signals::Codec` of the same DBC, for the
//! bench's DBC and for the generator's fixture: the metadata must agree (`check_layer`),
//! and on random values and random frames the generated encode and decode must give what
//! the codec gives, byte for byte and value for value.

use dct_signals::{Codec, DecodeError as CodecError, Frame, Payload, Range};
use proptest::prelude::*;

use crate::{DecodeError, Decoded, Layer, MessageMeta, SignalMeta};

/// The generated `BusMessage` of a layer, as the checks use it.
trait AnyBus: Copy {
    fn meta(&self) -> &'static MessageMeta;
    fn set(&mut self, index: usize, physical: f64) -> bool;
    fn get(&self, index: usize) -> Option<f64>;
    fn encode(&self, counter: u8) -> Frame;
    fn fill(&self, payload: &mut Payload);
    fn decode(frame: &Frame) -> Result<Decoded<Self>, DecodeError>;
}

macro_rules! any_bus {
    ($t:ty) => {
        impl AnyBus for $t {
            fn meta(&self) -> &'static MessageMeta {
                <$t>::meta(self)
            }
            fn set(&mut self, index: usize, physical: f64) -> bool {
                self.set_signal_value(index, physical)
            }
            fn get(&self, index: usize) -> Option<f64> {
                self.signal_value(index)
            }
            fn encode(&self, counter: u8) -> Frame {
                <$t>::encode(self, counter)
            }
            fn fill(&self, payload: &mut Payload) {
                <$t>::fill(self, payload)
            }
            fn decode(frame: &Frame) -> Result<Decoded<Self>, DecodeError> {
                <$t>::decode(frame)
            }
        }
    };
}

any_bus!(crate::generated::BusMessage);
any_bus!(crate::fixture::BusMessage);

/// Index of every value signal (not an E2E field) of a message.
fn value_signals(m: &MessageMeta) -> impl Iterator<Item = (usize, &'static SignalMeta)> + '_ {
    m.signals.iter().enumerate().filter(move |(_, s)| {
        m.e2e
            .is_none_or(|e| s.name != e.counter_signal && s.name != e.crc_signal)
    })
}

fn is_flag(s: &SignalMeta) -> bool {
    let l = s.layout;
    l.size == 1 && !l.signed && l.factor == 1.0 && l.offset == 0.0
}

/// A physical value for signal `s` from a fraction in 0..1: a table entry, a flag, or
/// an analog value up to 20 % of its span outside the range on either side (or NaN).
fn value_for(s: &SignalMeta, fraction: f64) -> f64 {
    let l = s.layout;
    if !s.values.is_empty() {
        let i = ((fraction * s.values.len() as f64) as usize).min(s.values.len() - 1);
        return s.values[i].0 as f64 * l.factor + l.offset;
    }
    if is_flag(s) {
        return f64::from(u8::from(fraction >= 0.5));
    }
    if fraction < 0.01 {
        return f64::NAN;
    }
    l.min + (fraction * 1.4 - 0.2) * (l.max - l.min)
}

fn fail(e: impl std::fmt::Display) -> TestCaseError {
    TestCaseError::fail(e.to_string())
}

/// Sets the same values in the generated struct and in a codec payload: the sealed frames
/// and the clamp counts must be the same.
fn encode_agrees<B: AnyBus>(
    codec: &Codec,
    mut msg: B,
    fractions: &[f64],
    counter: u8,
) -> Result<(), TestCaseError> {
    let meta = msg.meta();
    let m = codec.message(meta.name).map_err(fail)?;
    let mut payload = codec.payload(m.handle());
    for ((i, s), f) in value_signals(meta).zip(fractions.iter().cycle()) {
        let v = value_for(s, *f);
        prop_assert!(msg.set(i, v), "{}.{} refused {}", meta.name, s.name, v);
        let range = codec.set(&mut payload, m.signal(s.name).map_err(fail)?, v);
        prop_assert_ne!(range, Range::BadHandle);
    }
    prop_assert_eq!(
        msg.encode(counter),
        codec.seal(&payload, counter),
        "{}",
        meta.name
    );
    let mut filled = codec.payload(m.handle());
    msg.fill(&mut filled);
    prop_assert_eq!(filled.flagged(), payload.flagged(), "{} clamps", meta.name);
    prop_assert_eq!(codec.seal(&filled, counter), codec.seal(&payload, counter));
    Ok(())
}

/// Decodes random payload bytes, sealed by the codec, both ways: the values, the clamp
/// count, the invalid flag and the counter must agree.
fn decode_agrees<B: AnyBus>(
    codec: &Codec,
    meta: &MessageMeta,
    bytes: &[u8],
    counter: u8,
) -> Result<(), TestCaseError> {
    let m = codec.message(meta.name).map_err(fail)?;
    let mut payload = codec.payload(m.handle());
    let n = payload.data().len();
    payload.data_mut().copy_from_slice(&bytes[..n]);
    let frame = codec.seal(&payload, counter);
    let rx = codec.decode(&frame).map_err(fail)?;
    let d = B::decode(&frame).map_err(fail)?;
    prop_assert_eq!(d.counter, rx.counter);
    let data = frame.data();
    let (mut clamped, mut invalid) = (0u8, false);
    for (i, s) in value_signals(meta) {
        let sig = m.signal(s.name).map_err(fail)?;
        let v = codec.get(data, sig);
        let raw = s.layout.raw_number(codec.get_raw(data, sig));
        let named = s.values.iter().any(|&(r, _)| i128::from(r) == raw);
        let got = d.value.get(i);
        if !s.values.is_empty() && !named {
            invalid = true;
        } else if s.values.is_empty() && !is_flag(s) {
            let (lo, hi) = (s.layout.min, s.layout.max);
            clamped += u8::from(v < lo || v > hi);
            prop_assert_eq!(got, Some(v.clamp(lo, hi)), "{}.{}", meta.name, s.name);
        } else {
            prop_assert_eq!(got, Some(v), "{}.{}", meta.name, s.name);
        }
    }
    prop_assert_eq!((d.clamped, d.invalid), (clamped, invalid), "{}", meta.name);
    Ok(())
}

/// Frames the codec refuses, the generated decode refuses for the same reason.
fn rejects_alike<B: AnyBus>(codec: &Codec, frame: &Frame) -> Result<(), TestCaseError> {
    let got = B::decode(frame).map(|_| ());
    match codec.decode(frame) {
        Ok(_) => prop_assert!(got.is_ok(), "{:?}", got),
        Err(CodecError::UnknownId { id, extended }) => {
            prop_assert_eq!(got, Err(DecodeError::UnknownId { id, extended }))
        }
        Err(CodecError::WrongLength {
            expected, got: g, ..
        }) => prop_assert_eq!(got, Err(DecodeError::WrongLength { expected, got: g })),
        Err(CodecError::BadCrc {
            received, computed, ..
        }) => prop_assert_eq!(got, Err(DecodeError::BadCrc { received, computed })),
    }
    Ok(())
}

fn codec_of(layer: &Layer, dbc: &str) -> Codec {
    let codec = Codec::from_dbc_str(dbc).expect("the DBC loads");
    if let Err(e) = crate::check_layer(&codec, layer) {
        panic!("{e}");
    }
    codec
}

/// The properties for one generated layer: `$m` is its module, `$dbc` its DBC text.
macro_rules! layer_properties {
    ($name:ident, $m:path, $dbc:expr) => {
        mod $name {
            use super::*;
            use $m as layer;

            fn codec() -> Codec {
                codec_of(&layer::LAYER, $dbc)
            }

            #[test]
            fn the_metadata_matches_the_codec() {
                assert_eq!(codec().len(), layer::LAYER.messages.len());
            }

            proptest! {
                #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

                #[test]
                fn encode_matches_the_codec(
                    index in 0..layer::LAYER.messages.len(),
                    fractions in prop::collection::vec(0.0f64..1.0, 1..24),
                    counter in 0u8..16,
                ) {
                    let msg = layer::BusMessage::defaults()[index];
                    encode_agrees(&codec(), msg, &fractions, counter)?;
                }

                #[test]
                fn decode_matches_the_codec(
                    index in 0..layer::LAYER.messages.len(),
                    bytes in prop::collection::vec(any::<u8>(), 64),
                    counter in 0u8..16,
                ) {
                    let meta = layer::LAYER.messages[index];
                    decode_agrees::<layer::BusMessage>(&codec(), meta, &bytes, counter)?;
                }

                #[test]
                fn damaged_frames_are_refused_alike(
                    index in 0..layer::LAYER.messages.len(),
                    bytes in prop::collection::vec(any::<u8>(), 64),
                    damage in 0usize..4,
                    other_id in 0u32..0x800,
                ) {
                    let mut frame = layer::BusMessage::defaults()[index].encode(3);
                    let n = usize::from(frame.len);
                    match damage {
                        0 => frame.data[..n].copy_from_slice(&bytes[..n]),
                        1 => frame.data[bytes[0] as usize % n.max(1)] ^= 1 << (bytes[1] % 8),
                        2 => frame.len = bytes[0] % 65,
                        _ => frame.id = other_id,
                    }
                    rejects_alike::<layer::BusMessage>(&codec(), &frame)?;
                }
            }
        }
    };
}

layer_properties!(bench_layer, crate::generated, dct_signals::DEFAULT_DBC);
layer_properties!(
    fixture_layer,
    crate::fixture,
    include_str!("../tests/fixtures/next.dbc")
);
