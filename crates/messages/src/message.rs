//! The [`Message`] trait every generated struct implements: encode with an alive counter
//! into a sealed frame, decode with the identifier, length and CRC checked. The E2E
//! handling lives here once; the generated code only writes and reads its value signals.

use dct_signals::{Frame, Payload};

use crate::meta::MessageMeta;

/// What decoding noticed about the values of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Quality {
    /// Analog values outside their DBC range, clamped to it (saturating).
    pub clamped: u8,
    /// A value-table signal carried a raw value its table does not name.
    pub invalid: bool,
}

/// A decoded frame and what was wrong with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decoded<T> {
    pub value: T,
    /// The alive counter, for E2E-protected messages.
    pub counter: Option<u8>,
    /// Analog values outside the DBC range, clamped to it.
    pub clamped: u8,
    /// A value-table signal carried a raw value the table does not name: receivers must
    /// not apply the frame (its enum fields hold their defaults).
    pub invalid: bool,
}

impl<T> Decoded<T> {
    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Decoded<U> {
        Decoded {
            value: f(self.value),
            counter: self.counter,
            clamped: self.clamped,
            invalid: self.invalid,
        }
    }

    /// The value when it may be applied, `None` for an invalid frame; adds the clamped
    /// values to `clamped_total` either way.
    pub fn usable(self, clamped_total: &mut u64) -> Option<T> {
        *clamped_total += u64::from(self.clamped);
        (!self.invalid).then_some(self.value)
    }
}

/// A frame that is not a valid frame of the message asked for. `Copy`, no allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("unknown identifier 0x{id:X}")]
    UnknownId { id: u32, extended: bool },
    #[error("identifier 0x{got:X}, expected 0x{expected:X}")]
    WrongId { expected: u32, got: u32 },
    #[error("wrong length: {got} bytes, the DBC says {expected}")]
    WrongLength { expected: u8, got: u8 },
    #[error("E2E CRC wrong: received 0x{received:02X}, computed 0x{computed:02X}")]
    BadCrc { received: u8, computed: u8 },
}

/// One message of the DBC as a typed struct of physical values (generated).
pub trait Message: Copy + Default + PartialEq + std::fmt::Debug + 'static {
    const META: MessageMeta;

    /// Writes every value signal (not the E2E fields) into `data`; returns how many
    /// values were clamped to their range (or NaN, sent as the minimum).
    fn write(&self, data: &mut [u8]) -> u16;

    /// Reads every value signal from `data`, noting clamped and invalid ones.
    fn read(data: &[u8], quality: &mut Quality) -> Self;

    /// The physical value of signal `index` of [`MessageMeta::signals`] (a value-table
    /// entry as its raw value scaled, a flag as 0 or 1); `None` for the E2E fields.
    fn signal_value(&self, index: usize) -> Option<f64>;

    /// Sets signal `index` from a physical value; `false` (and nothing changed) for the
    /// E2E fields and for a value its table or flag cannot hold.
    fn set_signal_value(&mut self, index: usize, physical: f64) -> bool;

    /// The sealed frame: values, alive counter `counter` and CRC (E2E messages).
    fn encode(&self, counter: u8) -> Frame {
        let m = &Self::META;
        let mut frame = Frame {
            id: m.id,
            extended: m.extended,
            fd: m.is_fd(),
            len: m.len,
            ..Frame::default()
        };
        let data = frame.data_mut();
        self.write(data);
        if let Some(e2e) = &m.e2e {
            e2e.layout.seal(data, counter);
        }
        frame
    }

    /// Writes the values into a payload of the runtime codec (the transmit path, where
    /// fault injection and sealing follow), counting clamped values in it.
    fn fill(&self, payload: &mut Payload) {
        let flagged = self.write(payload.data_mut());
        payload.add_flagged(flagged);
    }

    /// Checks identifier, length and CRC, and reads the values. Never panics.
    fn decode(frame: &Frame) -> Result<Decoded<Self>, DecodeError> {
        let m = &Self::META;
        if frame.id != m.id || frame.extended != m.extended {
            return Err(DecodeError::WrongId {
                expected: m.id,
                got: frame.id,
            });
        }
        if frame.len != m.len || usize::from(frame.len) > frame.data.len() {
            return Err(DecodeError::WrongLength {
                expected: m.len,
                got: frame.len,
            });
        }
        let data = frame.data();
        let counter = match &m.e2e {
            Some(e2e) => Some(e2e.layout.check(data).map_err(|e| DecodeError::BadCrc {
                received: e.received,
                computed: e.computed,
            })?),
            None => None,
        };
        let mut q = Quality::default();
        let value = Self::read(data, &mut q);
        Ok(Decoded {
            value,
            counter,
            clamped: q.clamped,
            invalid: q.invalid,
        })
    }
}

/// A value table of the DBC as a Rust enum (generated).
pub trait ValueEnum: Copy + Default + PartialEq + 'static {
    /// Raw value and DBC name of every entry, by raw value.
    const ENTRIES: &'static [(i64, &'static str)];
    fn raw(self) -> i64;
    fn from_raw(raw: i64) -> Option<Self>;
}
