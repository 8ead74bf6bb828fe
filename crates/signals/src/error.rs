//! Typed errors: loading the DBC, looking names up, building and decoding frames.

use crate::codec::MessageHandle;

/// The DBC could not be turned into a codec. Every variant names what is wrong and where.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read DBC file {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("DBC parse error: {0}")]
    Parse(String),
    #[error("DBC: message {message} (id 0x{id:X}): {what}")]
    Message {
        message: String,
        id: u32,
        what: String,
    },
    #[error("DBC: message {message}, signal {signal}: {what}")]
    Signal {
        message: String,
        signal: String,
        what: String,
    },
    #[error("DBC: {0}")]
    Other(String),
}

/// A message or signal name that the DBC does not define.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LookupError {
    #[error("no message named {0:?} in the DBC")]
    NoMessage(String),
    #[error("message {message:?} has no signal named {signal:?}")]
    NoSignal { message: String, signal: String },
    #[error("signal {signal:?} has no value named {value:?} in its value table")]
    NoValue { signal: String, value: String },
}

/// A frame that could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("identifier 0x{id:X} does not fit in {} bits", if *.extended { 29 } else { 11 })]
    IdOutOfRange { id: u32, extended: bool },
    #[error("payload length {len} is not valid for a {} frame", if *.fd { "CAN FD" } else { "classic CAN" })]
    BadLength { len: usize, fd: bool },
}

/// A received frame that was not accepted. Counted by the receiver, never fatal.
/// `Copy` and allocation-free so that the hot path can return it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("unknown identifier 0x{id:X}")]
    UnknownId { id: u32, extended: bool },
    #[error("wrong length: {got} bytes, the DBC says {expected}")]
    WrongLength {
        msg: MessageHandle,
        expected: u8,
        got: u8,
    },
    #[error("E2E CRC wrong: received 0x{received:02X}, computed 0x{computed:02X}")]
    BadCrc {
        msg: MessageHandle,
        received: u8,
        computed: u8,
    },
}

impl DecodeError {
    /// The message the frame was identified as, when its identifier is known.
    pub fn message(&self) -> Option<MessageHandle> {
        match *self {
            Self::UnknownId { .. } => None,
            Self::WrongLength { msg, .. } | Self::BadCrc { msg, .. } => Some(msg),
        }
    }
}
