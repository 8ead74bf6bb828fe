//! What the generated code knows of the DBC, as `const` data: each message's identifier,
//! length, sender, cycle time, send type and E2E fields, each signal's field, scaling,
//! unit and value table, the nodes and the network attributes.

use dct_signals::{E2eLayout, SignalLayout};

/// `GenMsgSendType` of a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SendType {
    Cyclic,
    /// Any other value of the attribute's enum, by name ("Spontaneous", ...).
    Other(&'static str),
    /// The DBC does not say.
    Unspecified,
}

/// The value of a network attribute (`BA_ "Name" value;`), typed by its `BA_DEF_`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AttrValue {
    /// `INT` and `HEX`.
    Int(i64),
    /// `FLOAT`.
    Float(f64),
    /// `STRING`, and `ENUM` by the value's name.
    Str(&'static str),
}

/// One signal of a message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalMeta {
    /// The DBC's name.
    pub name: &'static str,
    /// The DBC's unit ("" for none).
    pub unit: &'static str,
    pub layout: SignalLayout,
    pub receivers: &'static [&'static str],
    /// The `VAL_` table: raw value and name, by raw value.
    pub values: &'static [(i64, &'static str)],
}

/// The E2E fields of a message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct E2eMeta {
    pub layout: E2eLayout,
    pub counter_signal: &'static str,
    pub crc_signal: &'static str,
}

/// One message of the DBC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MessageMeta {
    pub name: &'static str,
    /// 11-bit identifier, or 29-bit when `extended`.
    pub id: u32,
    pub extended: bool,
    /// Payload length, bytes; above 8 the message goes as CAN FD.
    pub len: u8,
    pub transmitter: Option<&'static str>,
    /// `GenMsgCycleTime`, ms; `None` for messages without one (or 0): sent on events.
    pub cycle_time_ms: Option<u32>,
    pub send_type: SendType,
    pub e2e: Option<E2eMeta>,
    /// Every signal, E2E fields included, in DBC order.
    pub signals: &'static [SignalMeta],
}

impl MessageMeta {
    /// Carried as CAN FD (payload longer than 8 bytes).
    pub const fn is_fd(&self) -> bool {
        self.len > 8
    }

    /// Sent periodically (it has a cycle time).
    pub const fn is_periodic(&self) -> bool {
        self.cycle_time_ms.is_some()
    }

    /// The signal named `name`.
    pub fn signal(&self, name: &str) -> Option<&'static SignalMeta> {
        self.signals.iter().find(|s| s.name == name)
    }
}

/// Everything generated from one DBC: what [`crate::check_layer`] compares with a codec.
#[derive(Clone, Copy, Debug)]
pub struct Layer {
    /// The DBC the code was generated from, relative to the workspace.
    pub source: &'static str,
    pub nodes: &'static [&'static str],
    pub messages: &'static [&'static MessageMeta],
    pub network: &'static [(&'static str, AttrValue)],
}

impl Layer {
    /// The message named `name`.
    pub fn message(&self, name: &str) -> Option<&'static MessageMeta> {
        self.messages.iter().copied().find(|m| m.name == name)
    }
}
