//! dct-signals: the bench's DBC and everything done with it on the hot path.
//! Parses `dbc/dct_bench.dbc` once into a [`Codec`]; encodes and decodes frames without
//! allocating; adds and checks the E2E alive counter and CRC-8 (SAE J1850).
//!
//! The DBC file (`dbc/dct_bench.dbc`) is the single source of truth: it is parsed once at
//! start with `can-dbc` (embedded by default, or loaded from another path), checked, and
//! turned into a [`Codec`]. The simulation thread then resolves message and signal handles
//! once and encodes/decodes into fixed-size [`Frame`] buffers without allocating:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let codec = dct_signals::Codec::embedded()?;
//! let msg = codec.message("TCU_ClutchCmd")?;
//! let force = msg.signal("Clutch1ForceTarget")?;
//! let mut payload = codec.payload(msg.handle());
//! codec.set(&mut payload, force, 4200.0);
//! let frame = codec.seal(&payload, 7); // alive counter 7, CRC written
//! let rx = codec.decode(&frame)?;       // checks length and CRC
//! assert_eq!(rx.counter, Some(7));
//! assert_eq!(codec.get(frame.data(), force), 4200.0);
//! # Ok(()) }
//! ```

#![forbid(unsafe_code)]

mod bits;
mod codec;
pub mod crc;
mod e2e;
mod error;
mod frame;
mod layout;
mod load;
mod stats;

pub use codec::{
    AttrValue, Codec, E2eDef, MessageDef, MessageHandle, MessageRef, Payload, RxMessage, SendType,
    SignalDef, SignalHandle,
};
pub use e2e::{CounterCheck, CounterStatus};
pub use error::{DecodeError, FrameError, LoadError, LookupError};
pub use frame::{Frame, MAX_CLASSIC_LEN, MAX_FD_LEN};
pub use layout::{ByteOrder, CrcMismatch, E2eLayout, Range, SignalLayout};
pub use stats::DecodeStats;

/// The bench's DBC, embedded at build time so that a binary needs no file to run.
pub const DEFAULT_DBC: &str = include_str!("../../../dbc/dct_bench.dbc");

/// Node name of the bench in the DBC.
pub const NODE_BENCH: &str = "BENCH";
/// Node name of the TCU under test in the DBC.
pub const NODE_TCU: &str = "TCU";
