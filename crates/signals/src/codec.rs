//! The codec: messages and signals from the DBC, handles, and the allocation-free
//! encode/decode used on the simulation thread.

use crate::error::{DecodeError, LookupError};
use crate::frame::Frame;
use crate::layout::{ByteOrder, CrcMismatch, E2eLayout, Range, SignalLayout};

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

    /// Position of the signal in its message, in DBC order.
    pub fn index(self) -> usize {
        usize::from(self.sig)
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
    pub(crate) order: ByteOrder,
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
    /// The DBC's `CM_ SG_` comment.
    pub comment: Option<String>,
}

impl SignalDef {
    /// Intel (little-endian) byte order; Motorola otherwise.
    pub fn is_intel(&self) -> bool {
        self.order == ByteOrder::Intel
    }

    pub fn byte_order(&self) -> ByteOrder {
        self.order
    }

    /// Field and scaling, for encode and decode.
    pub fn layout(&self) -> SignalLayout {
        SignalLayout {
            start_bit: self.start_bit,
            size: self.size,
            order: self.order,
            signed: self.signed,
            factor: self.factor,
            offset: self.offset,
            min: self.min,
            max: self.max,
        }
    }

    /// Physical value of a raw field value.
    pub fn to_physical(&self, raw: u64) -> f64 {
        self.layout().to_physical(raw)
    }

    /// Raw field value for a physical one, clamped to the signal's range.
    pub fn to_raw(&self, physical: f64) -> (u64, Range) {
        self.layout().to_raw(physical)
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

/// E2E protection of a message: data ID, alive counter and CRC signals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct E2eDef {
    pub data_id: u16,
    pub counter: SignalHandle,
    pub crc: SignalHandle,
    /// Payload byte that holds the CRC.
    pub crc_byte: usize,
    /// The fields, for sealing and checking frames.
    pub layout: E2eLayout,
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
    /// The DBC's `CM_ BO_` comment.
    pub comment: Option<String>,
}

impl MessageDef {
    /// Carried as CAN FD (payload longer than 8 bytes).
    pub fn is_fd(&self) -> bool {
        self.len > 8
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
    /// The payload bytes, for code that writes whole messages (generated encoders).
    pub fn data_mut(&mut self) -> &mut [u8] {
        self.frame.data_mut()
    }
    /// Values clamped or invalid since the payload was made (saturating).
    pub fn flagged(&self) -> u16 {
        self.flagged
    }
    /// Counts `n` more flagged values, written through [`Payload::data_mut`].
    pub fn add_flagged(&mut self, n: u16) {
        self.flagged = self.flagged.saturating_add(n);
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
    pub(crate) network_attributes: Vec<(String, AttrValue)>,
}

/// The value of a network attribute (`BA_ "Name" value;`), typed by its `BA_DEF_`.
#[derive(Clone, Debug, PartialEq)]
pub enum AttrValue {
    /// `INT` and `HEX`.
    Int(i64),
    /// `FLOAT`.
    Float(f64),
    /// `STRING`, and `ENUM` by the value's name.
    Str(String),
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

    /// Network attributes (`BA_DEF_` without an object type) with their values, the
    /// `BA_DEF_DEF_` default where the DBC sets none, in definition order.
    pub fn network_attributes(&self) -> &[(String, AttrValue)] {
        &self.network_attributes
    }

    /// The value of one network attribute.
    pub fn network_attribute(&self, name: &str) -> Option<&AttrValue> {
        self.network_attributes
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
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
        let range = def.layout().encode(payload.frame.data_mut(), physical);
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
        def.layout().write_raw(payload.frame.data_mut(), raw);
        Range::InRange
    }

    /// Decodes a physical value from a payload. NaN for a handle of another codec.
    pub fn get(&self, data: &[u8], sig: SignalHandle) -> f64 {
        match self.signal_def(sig) {
            Some(def) => def.layout().decode(data),
            None => f64::NAN,
        }
    }

    /// The raw field value (unsigned, low `size` bits). 0 for a handle of another codec.
    pub fn get_raw(&self, data: &[u8], sig: SignalHandle) -> u64 {
        match self.signal_def(sig) {
            Some(def) => def.layout().read_raw(data),
            None => 0,
        }
    }

    /// The finished frame: the alive counter written and the CRC computed over the final
    /// payload, for E2E-protected messages; unprotected ones are returned as they are.
    pub fn seal(&self, payload: &Payload, counter: u8) -> Frame {
        let mut frame = payload.frame;
        if let Some(e2e) = self.e2e_layout(payload.msg) {
            e2e.seal(frame.data_mut(), counter);
        }
        frame
    }

    fn e2e_layout(&self, msg: MessageHandle) -> Option<E2eLayout> {
        Some(self.def(msg)?.e2e?.layout)
    }

    /// Recomputes and writes the E2E CRC of a frame of `msg` (no-op if unprotected).
    pub fn write_crc(&self, msg: MessageHandle, frame: &mut Frame) {
        if let Some(e2e) = self.e2e_layout(msg) {
            e2e.write_crc(frame.data_mut());
        }
    }

    /// Overwrites the alive counter of a frame of `msg` without touching the CRC.
    pub fn write_counter(&self, msg: MessageHandle, frame: &mut Frame, counter: u8) {
        if let Some(e2e) = self.e2e_layout(msg) {
            e2e.counter.write_raw(frame.data_mut(), u64::from(counter));
        }
    }

    /// The alive counter in a frame of `msg`, for E2E-protected messages.
    pub fn counter_of(&self, msg: MessageHandle, data: &[u8]) -> Option<u8> {
        Some(self.e2e_layout(msg)?.counter_of(data))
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
        match e2e.layout.check(frame.data()) {
            Ok(counter) => Ok(RxMessage {
                msg,
                counter: Some(counter),
            }),
            Err(CrcMismatch { received, computed }) => Err(DecodeError::BadCrc {
                msg,
                received,
                computed,
            }),
        }
    }
}
