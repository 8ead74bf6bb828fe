//! The codec: messages and signals from the DBC, handles, and the allocation-free
//! encode/decode used on the simulation thread.

use crate::bits::{self, Order};
use crate::crc::e2e_crc;
use crate::error::{DecodeError, LookupError};
use crate::frame::Frame;

/// Index of a message in the codec. Resolve once with [`Codec::message`], then reuse.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MessageHandle(pub(crate) u16);

impl MessageHandle {
    /// Position of the message in [`Codec::messages`] order, for per-message tables.
    pub fn index(self) -> usize {
        usize::from(self.0)
    }
}

/// A signal of one message. Resolve once with [`MessageRef::signal`], then reuse.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SignalHandle {
    pub(crate) msg: u16,
    pub(crate) sig: u16,
}

impl SignalHandle {
    /// The message this signal belongs to.
    pub fn message(self) -> MessageHandle {
        MessageHandle(self.msg)
    }
}

/// `GenMsgSendType` of a message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SendType {
    Cyclic,
    /// Any other value of the attribute's enum, by name.
    Other(String),
    /// The DBC does not say.
    Unspecified,
}

/// A signal as the DBC defines it, with the physical range the codec enforces.
#[derive(Clone, Debug)]
pub struct SignalDef {
    pub name: String,
    pub start_bit: u32,
    pub size: u32,
    pub(crate) order: Order,
    pub signed: bool,
    pub factor: f64,
    pub offset: f64,
    /// Physical minimum enforced on encode: the DBC's, or the raw range's when the DBC
    /// gives `[0|0]`.
    pub min: f64,
    /// Physical maximum enforced on encode.
    pub max: f64,
    pub unit: String,
    pub receivers: Vec<String>,
    /// `VAL_` table: raw value and its name.
    pub value_table: Vec<(i64, String)>,
    pub(crate) raw_min: i128,
    pub(crate) raw_max: i128,
}

impl SignalDef {
    /// Intel (little-endian) byte order; Motorola otherwise.
    pub fn is_intel(&self) -> bool {
        self.order == Order::Intel
    }

    /// Physical value of a raw field value.
    pub fn to_physical(&self, raw: u64) -> f64 {
        let raw = if self.signed {
            bits::sign_extend(raw, self.size) as f64
        } else {
            raw as f64
        };
        raw * self.factor + self.offset
    }

    /// Raw field value for a physical one, clamped to the signal's range.
    pub fn to_raw(&self, physical: f64) -> (u64, Range) {
        if physical.is_nan() {
            let (raw, _) = self.to_raw(self.min);
            return (raw, Range::NotANumber);
        }
        let clamped_phys = physical.clamp(self.min, self.max);
        let mut range = if clamped_phys == physical {
            Range::InRange
        } else {
            Range::Clamped
        };
        // Float-to-int `as` saturates, so huge values cannot wrap here.
        let raw = ((clamped_phys - self.offset) / self.factor).round() as i128;
        let raw_clamped = raw.clamp(self.raw_min, self.raw_max);
        if raw_clamped != raw {
            range = Range::Clamped;
        }
        let bits = (raw_clamped as u64) & mask(self.size);
        (bits, range)
    }

    /// One least significant bit, in physical units.
    pub fn lsb(&self) -> f64 {
        self.factor.abs()
    }

    /// Name of a raw value in the value table.
    pub fn value_name(&self, raw: i64) -> Option<&str> {
        self.value_table
            .iter()
            .find(|(v, _)| *v == raw)
            .map(|(_, n)| n.as_str())
    }
}

fn mask(size: u32) -> u64 {
    if size >= 64 {
        u64::MAX
    } else {
        (1u64 << size) - 1
    }
}

/// E2E protection of a message: data ID, alive counter and CRC signals.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct E2eDef {
    pub data_id: u16,
    pub counter: SignalHandle,
    pub crc: SignalHandle,
    /// Payload byte that holds the CRC.
    pub crc_byte: usize,
}

/// A message as the DBC defines it.
#[derive(Clone, Debug)]
pub struct MessageDef {
    pub name: String,
    pub id: u32,
    pub extended: bool,
    /// Payload length in bytes; above 8 the message is sent as CAN FD.
    pub len: u8,
    pub transmitter: Option<String>,
    /// `GenMsgCycleTime` in ms, when the message is periodic.
    pub cycle_time_ms: Option<u32>,
    pub send_type: SendType,
    pub signals: Vec<SignalDef>,
    pub e2e: Option<E2eDef>,
}

impl MessageDef {
    /// Carried as CAN FD (payload longer than 8 bytes).
    pub fn is_fd(&self) -> bool {
        self.len > 8
    }
}

/// How an encoded value relates to the signal's range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Range {
    InRange,
    /// Outside the signal's range: the nearest limit was sent.
    Clamped,
    /// NaN: the signal's minimum was sent.
    NotANumber,
    /// The handle belongs to another message (or codec): nothing was written.
    BadHandle,
}

impl Range {
    /// The value was not sent as given.
    pub fn is_flagged(self) -> bool {
        self != Range::InRange
    }
}

/// A frame being filled on the transmit side, with the count of flagged values.
#[derive(Clone, Copy, Debug)]
pub struct Payload {
    msg: MessageHandle,
    frame: Frame,
    flagged: u16,
}

impl Payload {
    pub fn message(&self) -> MessageHandle {
        self.msg
    }
    pub fn frame(&self) -> &Frame {
        &self.frame
    }
    pub fn data(&self) -> &[u8] {
        self.frame.data()
    }
    /// Values clamped or invalid since the payload was made (saturating).
    pub fn flagged(&self) -> u16 {
        self.flagged
    }
}

/// An accepted received frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RxMessage {
    pub msg: MessageHandle,
    /// The alive counter, for E2E-protected messages.
    pub counter: Option<u8>,
}

/// Every message of the DBC, ready for the hot path. Immutable after loading: share it
/// between threads behind an `Arc`.
#[derive(Clone, Debug)]
pub struct Codec {
    pub(crate) messages: Vec<MessageDef>,
    /// (identifier key, message index), sorted by key for binary search.
    pub(crate) by_key: Vec<(u32, u16)>,
    pub(crate) nodes: Vec<String>,
}

/// Identifier key: the 29/11-bit identifier with the extended flag in bit 31.
pub(crate) fn id_key(id: u32, extended: bool) -> u32 {
    id | (u32::from(extended) << 31)
}

/// A message of a codec, borrowed for name lookups.
#[derive(Clone, Copy)]
pub struct MessageRef<'c> {
    codec: &'c Codec,
    index: u16,
}

impl<'c> MessageRef<'c> {
    pub fn handle(&self) -> MessageHandle {
        MessageHandle(self.index)
    }

    pub fn def(&self) -> &'c MessageDef {
        &self.codec.messages[usize::from(self.index)]
    }

    pub fn name(&self) -> &'c str {
        &self.def().name
    }

    /// The handle of the signal named `name`.
    pub fn signal(&self, name: &str) -> Result<SignalHandle, LookupError> {
        self.def()
            .signals
            .iter()
            .position(|s| s.name == name)
            .map(|i| SignalHandle {
                msg: self.index,
                sig: i as u16,
            })
            .ok_or_else(|| LookupError::NoSignal {
                message: self.def().name.clone(),
                signal: name.to_string(),
            })
    }

    /// Every signal with its handle, in DBC order.
    pub fn signals(&self) -> impl Iterator<Item = (SignalHandle, &'c SignalDef)> + 'c {
        let index = self.index;
        self.def().signals.iter().enumerate().map(move |(i, s)| {
            (
                SignalHandle {
                    msg: index,
                    sig: i as u16,
                },
                s,
            )
        })
    }
}

impl Codec {
    /// The codec of the embedded DBC (`dbc/dct_bench.dbc` at build time).
    pub fn embedded() -> Result<Self, crate::LoadError> {
        Self::from_dbc_str(crate::DEFAULT_DBC)
    }

    /// Node names (`BU_`).
    pub fn nodes(&self) -> &[String] {
        &self.nodes
    }

    /// Number of messages; handles index `0..len`.
    pub fn len(&self) -> usize {
        self.messages.len()
    }

    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }

    /// The message named `name`.
    pub fn message(&self, name: &str) -> Result<MessageRef<'_>, LookupError> {
        self.messages
            .iter()
            .position(|m| m.name == name)
            .map(|i| MessageRef {
                codec: self,
                index: i as u16,
            })
            .ok_or_else(|| LookupError::NoMessage(name.to_string()))
    }

    /// The message with this handle. `None` for a handle of another codec.
    pub fn message_ref(&self, msg: MessageHandle) -> Option<MessageRef<'_>> {
        (msg.index() < self.messages.len()).then_some(MessageRef {
            codec: self,
            index: msg.0,
        })
    }

    /// The definition of a message.
    pub fn def(&self, msg: MessageHandle) -> Option<&MessageDef> {
        self.messages.get(msg.index())
    }

    /// The definition of a signal.
    pub fn signal_def(&self, sig: SignalHandle) -> Option<&SignalDef> {
        self.messages
            .get(usize::from(sig.msg))?
            .signals
            .get(usize::from(sig.sig))
    }

    /// Every message, in DBC order.
    pub fn messages(&self) -> impl Iterator<Item = MessageRef<'_>> {
        (0..self.messages.len()).map(move |i| MessageRef {
            codec: self,
            index: i as u16,
        })
    }

    /// Messages whose transmitter is `node`.
    pub fn messages_sent_by<'a>(&'a self, node: &'a str) -> impl Iterator<Item = MessageRef<'a>> {
        self.messages()
            .filter(move |m| m.def().transmitter.as_deref() == Some(node))
    }

    /// The message that carries this identifier.
    pub fn lookup(&self, id: u32, extended: bool) -> Option<MessageHandle> {
        let key = id_key(id, extended);
        self.by_key
            .binary_search_by_key(&key, |&(k, _)| k)
            .ok()
            .map(|i| MessageHandle(self.by_key[i].1))
    }

    /// The raw value of `value` in the signal's value table, as a physical value ready for
    /// [`Codec::set`]. Enumerations are looked up once at start, never restated in code.
    pub fn enum_value(&self, sig: SignalHandle, value: &str) -> Result<f64, LookupError> {
        let def = self.signal_def(sig).ok_or_else(|| LookupError::NoValue {
            signal: format!("{sig:?}"),
            value: value.to_string(),
        })?;
        def.value_table
            .iter()
            .find(|(_, n)| n == value)
            .map(|&(raw, _)| raw as f64 * def.factor + def.offset)
            .ok_or_else(|| LookupError::NoValue {
                signal: def.name.clone(),
                value: value.to_string(),
            })
    }

    /// An all-zero payload of the message's length. `msg` of another codec gives an
    /// empty frame with identifier 0.
    pub fn payload(&self, msg: MessageHandle) -> Payload {
        let mut frame = Frame::default();
        if let Some(def) = self.def(msg) {
            frame.id = def.id;
            frame.extended = def.extended;
            frame.fd = def.is_fd();
            frame.len = def.len;
        }
        Payload {
            msg,
            frame,
            flagged: 0,
        }
    }

    /// Encodes a physical value. Out of range: clamped and flagged, never wrapped.
    pub fn set(&self, payload: &mut Payload, sig: SignalHandle, physical: f64) -> Range {
        if sig.msg != payload.msg.0 {
            return Range::BadHandle;
        }
        let Some(def) = self.signal_def(sig) else {
            return Range::BadHandle;
        };
        let (raw, range) = def.to_raw(physical);
        bits::write(
            payload.frame.data_mut(),
            def.order,
            def.start_bit,
            def.size,
            raw,
        );
        if range.is_flagged() {
            payload.flagged = payload.flagged.saturating_add(1);
        }
        range
    }

    /// Writes a raw field value (low `size` bits). For fault injection and tests.
    pub fn set_raw(&self, payload: &mut Payload, sig: SignalHandle, raw: u64) -> Range {
        if sig.msg != payload.msg.0 {
            return Range::BadHandle;
        }
        let Some(def) = self.signal_def(sig) else {
            return Range::BadHandle;
        };
        bits::write(
            payload.frame.data_mut(),
            def.order,
            def.start_bit,
            def.size,
            raw,
        );
        Range::InRange
    }

    /// Decodes a physical value from a payload. NaN for a handle of another codec.
    pub fn get(&self, data: &[u8], sig: SignalHandle) -> f64 {
        match self.signal_def(sig) {
            Some(def) => def.to_physical(bits::read(data, def.order, def.start_bit, def.size)),
            None => f64::NAN,
        }
    }

    /// The raw field value (unsigned, low `size` bits). 0 for a handle of another codec.
    pub fn get_raw(&self, data: &[u8], sig: SignalHandle) -> u64 {
        match self.signal_def(sig) {
            Some(def) => bits::read(data, def.order, def.start_bit, def.size),
            None => 0,
        }
    }

    /// The finished frame: the alive counter written and the CRC computed over the final
    /// payload, for E2E-protected messages; unprotected ones are returned as they are.
    pub fn seal(&self, payload: &Payload, counter: u8) -> Frame {
        let mut frame = payload.frame;
        if let Some(e2e) = self.def(payload.msg).and_then(|d| d.e2e) {
            self.write_field(&mut frame, e2e.counter, u64::from(counter));
            self.write_crc(payload.msg, &mut frame);
        }
        frame
    }

    /// Recomputes and writes the E2E CRC of a frame of `msg` (no-op if unprotected).
    pub fn write_crc(&self, msg: MessageHandle, frame: &mut Frame) {
        if let Some(e2e) = self.def(msg).and_then(|d| d.e2e) {
            let crc = e2e_crc(e2e.data_id, frame.data(), e2e.crc_byte);
            self.write_field(frame, e2e.crc, u64::from(crc));
        }
    }

    /// Overwrites the alive counter of a frame of `msg` without touching the CRC.
    pub fn write_counter(&self, msg: MessageHandle, frame: &mut Frame, counter: u8) {
        if let Some(e2e) = self.def(msg).and_then(|d| d.e2e) {
            self.write_field(frame, e2e.counter, u64::from(counter));
        }
    }

    /// The alive counter in a frame of `msg`, for E2E-protected messages.
    pub fn counter_of(&self, msg: MessageHandle, data: &[u8]) -> Option<u8> {
        let e2e = self.def(msg)?.e2e?;
        Some(self.get_raw(data, e2e.counter) as u8)
    }

    fn write_field(&self, frame: &mut Frame, sig: SignalHandle, raw: u64) {
        if let Some(def) = self.signal_def(sig) {
            bits::write(frame.data_mut(), def.order, def.start_bit, def.size, raw);
        }
    }

    /// Identifies a received frame and checks its length and E2E CRC. Never panics and
    /// never allocates; rejected frames are for the caller to count.
    pub fn decode(&self, frame: &Frame) -> Result<RxMessage, DecodeError> {
        let msg = self
            .lookup(frame.id, frame.extended)
            .ok_or(DecodeError::UnknownId {
                id: frame.id,
                extended: frame.extended,
            })?;
        let def = &self.messages[msg.index()];
        if frame.len != def.len || usize::from(frame.len) > frame.data.len() {
            return Err(DecodeError::WrongLength {
                msg,
                expected: def.len,
                got: frame.len,
            });
        }
        let Some(e2e) = def.e2e else {
            return Ok(RxMessage { msg, counter: None });
        };
        let data = frame.data();
        let computed = e2e_crc(e2e.data_id, data, e2e.crc_byte);
        let received = self.get_raw(data, e2e.crc) as u8;
        if computed != received {
            return Err(DecodeError::BadCrc {
                msg,
                received,
                computed,
            });
        }
        Ok(RxMessage {
            msg,
            counter: Some(self.get_raw(data, e2e.counter) as u8),
        })
    }
}
