//! DBC text to [`Codec`]: parse with can-dbc, then check everything the hot path relies
//! on, so that encode/decode never needs to.

use std::path::Path;

use can_dbc::{
    AttributeDefinition, AttributeValue, AttributeValueType, ByteOrder, Dbc, Message, MessageId,
    MultiplexIndicator, NumericValue, ValueType,
};

use crate::bits::{self, Order};
use crate::codec::{
    id_key, AttrValue, Codec, E2eDef, MessageDef, MessageHandle, SendType, SignalDef, SignalHandle,
};
use crate::error::LoadError;
use crate::frame::{is_valid_fd_len, MAX_FD_LEN};
use crate::layout::E2eLayout;

const ATTR_CYCLE_TIME: &str = "GenMsgCycleTime";
const ATTR_SEND_TYPE: &str = "GenMsgSendType";
const ATTR_E2E_DATA_ID: &str = "E2E_DataID";
const ATTR_E2E_COUNTER: &str = "E2E_CounterSignal";
const ATTR_E2E_CRC: &str = "E2E_CrcSignal";

impl Codec {
    /// Parses and checks DBC text.
    pub fn from_dbc_str(text: &str) -> Result<Self, LoadError> {
        // The parser is a third-party crate fed with arbitrary files: a panic inside it
        // becomes an error here instead of taking the bench down.
        let parsed = std::panic::catch_unwind(|| Dbc::try_from(text))
            .map_err(|_| LoadError::Parse("the DBC parser panicked on this input".into()))?
            .map_err(|e| LoadError::Parse(e.to_string()))?;
        build(&parsed)
    }

    /// Reads, parses and checks a DBC file (UTF-8, or Windows-1252 as DBC editors write).
    pub fn from_path(path: impl AsRef<Path>) -> Result<Self, LoadError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| LoadError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let text = match String::from_utf8(bytes) {
            Ok(t) => t,
            // Windows-1252 maps every byte to a character: decode it as such.
            Err(e) => e.into_bytes().iter().map(|&b| cp1252(b)).collect(),
        };
        Self::from_dbc_str(&text)
    }
}

/// Windows-1252 to Unicode; only comments and units ever hold such characters.
fn cp1252(b: u8) -> char {
    const HIGH: [char; 32] = [
        '€', '\u{81}', '‚', 'ƒ', '„', '…', '†', '‡', 'ˆ', '‰', 'Š', '‹', 'Œ', '\u{8D}', 'Ž',
        '\u{8F}', '\u{90}', '‘', '’', '“', '”', '•', '–', '—', '˜', '™', 'š', '›', 'œ', '\u{9D}',
        'ž', 'Ÿ',
    ];
    match b {
        0x80..=0x9F => HIGH[usize::from(b - 0x80)],
        _ => char::from(b),
    }
}

fn numeric(v: &NumericValue) -> f64 {
    match *v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn attr_number(v: &AttributeValue) -> Option<f64> {
    match *v {
        AttributeValue::Uint(u) => Some(u as f64),
        AttributeValue::Int(i) => Some(i as f64),
        AttributeValue::Double(d) => Some(d),
        AttributeValue::String(_) => None,
    }
}

fn split_id(id: MessageId) -> (u32, bool) {
    match id {
        MessageId::Standard(s) => (u32::from(s), false),
        MessageId::Extended(e) => (e, true),
    }
}

fn build(dbc: &Dbc) -> Result<Codec, LoadError> {
    if dbc.messages.len() > usize::from(u16::MAX) {
        return Err(LoadError::Other("more than 65535 messages".into()));
    }
    let send_type_names = dbc.attribute_definitions.iter().find_map(|d| match d {
        AttributeDefinition::Message(name, AttributeValueType::Enum(values))
            if name == ATTR_SEND_TYPE =>
        {
            Some(values.clone())
        }
        _ => None,
    });

    let mut messages = Vec::with_capacity(dbc.messages.len());
    let mut by_key = Vec::with_capacity(dbc.messages.len());
    for (index, m) in dbc.messages.iter().enumerate() {
        let def = build_message(dbc, m, index as u16, send_type_names.as_deref(), &messages)?;
        by_key.push((id_key(def.id, def.extended), index as u16));
        messages.push(def);
    }
    by_key.sort_unstable();
    if let Some(w) = by_key.windows(2).find(|w| w[0].0 == w[1].0) {
        let m = &messages[usize::from(w[1].1)];
        return Err(LoadError::Message {
            message: m.name.clone(),
            id: m.id,
            what: "identifier used by two messages".into(),
        });
    }
    Ok(Codec {
        messages,
        by_key,
        nodes: dbc.nodes.iter().map(|n| n.0.clone()).collect(),
        network_attributes: network_attributes(dbc)?,
    })
}

/// One message of the DBC, checked against itself and the messages `before` it.
/// `send_type_names`: the values of the send-type enum, if the DBC defines one.
fn build_message(
    dbc: &Dbc,
    m: &Message,
    index: u16,
    send_type_names: Option<&[String]>,
    before: &[MessageDef],
) -> Result<MessageDef, LoadError> {
    let (id, extended) = split_id(m.id);
    let fail = |what: String| LoadError::Message {
        message: m.name.clone(),
        id,
        what,
    };
    if !extended && id > 0x7FF {
        return Err(fail("standard identifier above 0x7FF".into()));
    }
    let len = usize::try_from(m.size).unwrap_or(usize::MAX);
    if len > MAX_FD_LEN || !is_valid_fd_len(len) {
        return Err(fail(format!(
            "length {} is not a CAN or CAN FD length",
            m.size
        )));
    }
    if before.iter().any(|o| o.name == m.name) {
        return Err(fail("message name defined twice".into()));
    }
    if m.signals.len() > usize::from(u16::MAX) {
        return Err(fail("more than 65535 signals".into()));
    }
    let signals = build_signals(dbc, m, len)?;
    let cycle_time_ms = dbc
        .resolved_message_attribute(m.id, ATTR_CYCLE_TIME)
        .and_then(attr_number)
        .filter(|&ms| ms > 0.0 && ms <= f64::from(u32::MAX))
        .map(|ms| ms.round() as u32);
    let send_type = message_send_type(dbc, m, send_type_names).map_err(fail)?;
    let e2e = build_e2e(dbc, m.id, MessageHandle(index), &signals).map_err(fail)?;
    Ok(MessageDef {
        name: m.name.clone(),
        id,
        extended,
        len: len as u8,
        transmitter: m.transmitter.clone(),
        cycle_time_ms,
        send_type,
        signals,
        e2e,
        comment: dbc.message_comment(m.id).map(str::to_string),
    })
}

/// The signals of a message of `len` bytes: each checked, no two with one name, no bit used
/// twice.
fn build_signals(dbc: &Dbc, m: &Message, len: usize) -> Result<Vec<SignalDef>, LoadError> {
    let mut signals = Vec::with_capacity(m.signals.len());
    let mut used = [0u8; MAX_FD_LEN];
    for s in &m.signals {
        let sig = build_signal(dbc, m.id, s, len, &mut used).map_err(|what| LoadError::Signal {
            message: m.name.clone(),
            signal: s.name.clone(),
            what,
        })?;
        if signals.iter().any(|o: &SignalDef| o.name == sig.name) {
            let (id, _) = split_id(m.id);
            return Err(LoadError::Message {
                message: m.name.clone(),
                id,
                what: format!("signal {} defined twice", sig.name),
            });
        }
        signals.push(sig);
    }
    Ok(signals)
}

/// The message's send type attribute, a string or an index into the enum's values.
fn message_send_type(
    dbc: &Dbc,
    m: &Message,
    send_type_names: Option<&[String]>,
) -> Result<SendType, String> {
    Ok(match dbc.resolved_message_attribute(m.id, ATTR_SEND_TYPE) {
        None => SendType::Unspecified,
        Some(AttributeValue::String(s)) => send_type_of(s),
        Some(v) => {
            let name = attr_number(v).and_then(|i| send_type_names?.get(i as usize).cloned());
            match name {
                Some(n) => send_type_of(&n),
                None => return Err(format!("{ATTR_SEND_TYPE} value outside its enum")),
            }
        }
    })
}

/// Every network attribute defined (`BA_DEF_ "Name" ...;`), with its `BA_` value or its
/// default, typed by the definition.
fn network_attributes(dbc: &Dbc) -> Result<Vec<(String, AttrValue)>, LoadError> {
    let mut out = Vec::new();
    for def in &dbc.attribute_definitions {
        let AttributeDefinition::Plain(name, kind) = def else {
            continue;
        };
        let value = dbc
            .attribute_values_database
            .iter()
            .find(|a| &a.name == name)
            .map(|a| &a.value)
            .or_else(|| dbc.attribute_default(name));
        let Some(value) = value else {
            continue;
        };
        let fail = |what: &str| LoadError::Other(format!("network attribute {name}: {what}"));
        let typed = match (kind, value) {
            (AttributeValueType::String, AttributeValue::String(s)) => AttrValue::Str(s.clone()),
            (AttributeValueType::Enum(names), v) => match v {
                AttributeValue::String(s) if names.contains(s) => AttrValue::Str(s.clone()),
                v => attr_number(v)
                    .and_then(|i| names.get(i as usize))
                    .map(|n| AttrValue::Str(n.clone()))
                    .ok_or_else(|| fail("value outside its enum"))?,
            },
            (AttributeValueType::Float(..), v) => {
                AttrValue::Float(attr_number(v).ok_or_else(|| fail("not a number"))?)
            }
            (AttributeValueType::Int(..) | AttributeValueType::Hex(..), v) => match *v {
                AttributeValue::Int(i) => AttrValue::Int(i),
                AttributeValue::Uint(u) => {
                    AttrValue::Int(i64::try_from(u).map_err(|_| fail("beyond 64-bit range"))?)
                }
                _ => return Err(fail("not an integer")),
            },
            (AttributeValueType::String, _) => return Err(fail("not a string")),
        };
        out.push((name.clone(), typed));
    }
    Ok(out)
}

fn send_type_of(name: &str) -> SendType {
    if name == "Cyclic" {
        SendType::Cyclic
    } else {
        SendType::Other(name.to_string())
    }
}

fn build_signal(
    dbc: &Dbc,
    msg_id: MessageId,
    s: &can_dbc::Signal,
    len: usize,
    used: &mut [u8; MAX_FD_LEN],
) -> Result<SignalDef, String> {
    if s.multiplexer_indicator != MultiplexIndicator::Plain {
        return Err("multiplexed signals are not supported".into());
    }
    if s.size == 0 || s.size > 64 {
        return Err(format!("size {} outside 1..=64 bits", s.size));
    }
    if s.start_bit >= (MAX_FD_LEN as u64) * 8 {
        return Err(format!("start bit {} beyond 64 bytes", s.start_bit));
    }
    let (start, size) = (s.start_bit as u32, s.size as u32);
    let order = match s.byte_order {
        ByteOrder::LittleEndian => Order::Intel,
        ByteOrder::BigEndian => Order::Motorola,
    };
    if bits::bytes_needed(order, start, size) > len {
        return Err(format!("does not fit in the message's {len} bytes"));
    }
    // Overlap: write all ones into an empty buffer and compare with the bits in use.
    let mut footprint = [0u8; MAX_FD_LEN];
    bits::write(&mut footprint, order, start, size, u64::MAX);
    if footprint.iter().zip(used.iter()).any(|(a, b)| a & b != 0) {
        return Err("overlaps another signal".into());
    }
    for (u, f) in used.iter_mut().zip(footprint) {
        *u |= f;
    }
    if !s.factor.is_finite() || s.factor == 0.0 || !s.offset.is_finite() {
        return Err(format!(
            "factor {} / offset {} unusable",
            s.factor, s.offset
        ));
    }
    let signed = s.value_type == ValueType::Signed;
    let (raw_min, raw_max): (i128, i128) = if signed {
        (-(1i128 << (size - 1)), (1i128 << (size - 1)) - 1)
    } else {
        (0, (1i128 << size) - 1)
    };
    let phys_a = raw_min as f64 * s.factor + s.offset;
    let phys_b = raw_max as f64 * s.factor + s.offset;
    let (mut min, mut max) = (numeric(&s.min), numeric(&s.max));
    if min == 0.0 && max == 0.0 {
        // DBC convention: [0|0] means no range beyond the raw one.
        min = phys_a.min(phys_b);
        max = phys_a.max(phys_b);
    }
    if !min.is_finite() || !max.is_finite() || min > max {
        return Err(format!("range [{min}|{max}] unusable"));
    }
    let value_table = dbc
        .value_descriptions_for_signal(msg_id, &s.name)
        .map(|v| v.iter().map(|d| (d.id, d.description.clone())).collect())
        .unwrap_or_default();
    let comment = dbc.signal_comment(msg_id, &s.name).map(str::to_string);
    Ok(SignalDef {
        name: s.name.clone(),
        start_bit: start,
        size,
        order,
        signed,
        factor: s.factor,
        offset: s.offset,
        min,
        max,
        unit: s.unit.clone(),
        receivers: s.receivers.clone(),
        value_table,
        comment,
    })
}

fn build_e2e(
    dbc: &Dbc,
    msg_id: MessageId,
    handle: MessageHandle,
    signals: &[SignalDef],
) -> Result<Option<E2eDef>, String> {
    // Only explicit per-message values count: a default would protect every message.
    let Some(data_id) = dbc.message_attribute(msg_id, ATTR_E2E_DATA_ID) else {
        return Ok(None);
    };
    let data_id = attr_number(data_id)
        .filter(|&v| (0.0..=65535.0).contains(&v) && v.fract() == 0.0)
        .ok_or(format!("{ATTR_E2E_DATA_ID} must be an integer 0..=65535"))?
        as u16;
    let named = |attr: &str| -> Result<(usize, &SignalDef), String> {
        let name = match dbc.message_attribute(msg_id, attr) {
            Some(AttributeValue::String(s)) => s,
            _ => return Err(format!("{ATTR_E2E_DATA_ID} given but {attr} missing")),
        };
        signals
            .iter()
            .enumerate()
            .find(|(_, s)| &s.name == name)
            .ok_or(format!("{attr} names {name:?}, no such signal"))
    };
    let (counter_i, counter) = named(ATTR_E2E_COUNTER)?;
    let (crc_i, crc) = named(ATTR_E2E_CRC)?;
    if counter.size > 8 || counter.signed {
        return Err("the alive counter must be unsigned, at most 8 bits".into());
    }
    let aligned = match crc.order {
        Order::Intel => crc.start_bit % 8 == 0,
        Order::Motorola => crc.start_bit % 8 == 7,
    };
    if crc.size != 8 || crc.signed || !aligned {
        return Err("the CRC must be one whole unsigned byte".into());
    }
    Ok(Some(E2eDef {
        layout: E2eLayout {
            data_id,
            counter: counter.layout(),
            crc: crc.layout(),
        },
        data_id,
        counter: SignalHandle {
            msg: handle.0,
            sig: counter_i as u16,
        },
        crc: SignalHandle {
            msg: handle.0,
            sig: crc_i as u16,
        },
        crc_byte: (crc.start_bit / 8) as usize,
    }))
}
