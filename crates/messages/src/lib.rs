//! dct-messages: one typed struct per message of `dbc/dct_bench.dbc`, generated at build
//! time; physical values in the DBC's units, the E2E counter and CRC handled once.
//! Encoding and decoding allocate nothing; [`check_layer`] proves a DBC matches the layer.
//!
//! ```
//! use dct_messages::{BenchEngine, Message};
//! let engine = BenchEngine {
//!     engine_speed_rpm: 1800.0,
//!     engine_torque_actual_nm: 120.0,
//!     pedal_position_pct: 30.0,
//! };
//! let frame = engine.encode(7); // alive counter 7, CRC-8 written
//! let rx = BenchEngine::decode(&frame)?; // id, length and CRC checked
//! assert_eq!((rx.value, rx.counter, rx.clamped, rx.invalid), (engine, Some(7), 0, false));
//! # Ok::<(), dct_messages::DecodeError>(())
//! ```
//!
//! The code comes from `dct-messages-gen` (this crate's build script); read it in
//! `target/*/build/dct-messages-*/out/dct_bench.rs`, or print it with
//! `cargo run -p dct-messages-gen --example print`. docs/bus.md says how to add a signal.

mod check;
#[cfg(test)]
mod cross_check;
pub mod field;
pub mod meaning;
mod message;
mod meta;

pub use check::{check_layer, LayerMismatch};
pub use dct_signals::{ByteOrder, E2eLayout, Frame, Payload, SignalLayout};
pub use message::{DecodeError, Decoded, Message, Quality, ValueEnum};
pub use meta::{AttrValue, E2eMeta, Layer, MessageMeta, SendType, SignalMeta};

/// The code generated from `dbc/dct_bench.dbc` (re-exported at the crate root).
pub mod generated {
    include!(concat!(env!("OUT_DIR"), "/dct_bench.rs"));
}
pub use generated::*;

/// Checks that `codec` describes exactly the frames this layer was generated from.
pub fn check_codec(codec: &dct_signals::Codec) -> Result<(), LayerMismatch> {
    check_layer(codec, &LAYER)
}

/// The layer generated from `tests/fixtures/next.dbc`: a DBC with an event-sent message,
/// a 40-bit signal, a network attribute and the other cases the generator must handle.
#[cfg(test)]
#[allow(dead_code)]
mod fixture {
    include!(concat!(env!("OUT_DIR"), "/fixture.rs"));
}
#[cfg(test)]
mod fixture_tests;
