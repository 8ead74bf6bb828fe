//! What to generate, decided from the codec before any code is written: each message's
//! struct and fields, which signals are flags or value-table enums, and one enum per
//! distinct value table (signals with the same table share it).

use std::collections::HashSet;

use dct_signals::{Codec, MessageDef, SignalDef};

use crate::names::{common_name, const_name, field_name, type_name};
use crate::GenError;

/// Names the crate that includes the generated code defines itself.
const RESERVED_TYPES: &[&str] = &[
    "AttrValue",
    "BusMessage",
    "ByteOrder",
    "DecodeError",
    "Decoded",
    "E2eLayout",
    "E2eMeta",
    "Frame",
    "Layer",
    "LayerMismatch",
    "Message",
    "MessageMeta",
    "Payload",
    "Quality",
    "SendType",
    "SignalLayout",
    "SignalMeta",
    "ValueEnum",
    // The prelude's names, which the generated code uses unqualified.
    "Option",
    "Some",
    "None",
    "Result",
    "Ok",
    "Err",
];

/// Associated constants every message struct has.
const RESERVED_CONSTS: &[&str] = &[
    "NAME",
    "ID",
    "EXTENDED",
    "LEN",
    "TRANSMITTER",
    "CYCLE_TIME_MS",
    "SEND_TYPE",
    "E2E_DATA_ID",
    "SIGNALS",
    "META",
];

/// How a signal is held in its struct.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Physical value in the DBC's unit.
    Float,
    /// 1 bit, raw = physical: `bool`.
    Flag,
    /// A value table: the enum `Plan::tables[i]`.
    Enum(usize),
}

pub struct Field {
    /// Index of the signal in its message.
    pub signal: usize,
    pub name: String,
    pub kind: Kind,
}

pub struct Msg<'c> {
    pub def: &'c MessageDef,
    pub type_name: String,
    /// The associated constant of each signal, in DBC order.
    pub consts: Vec<String>,
    /// The value signals (not the E2E fields), in DBC order.
    pub fields: Vec<Field>,
}

pub struct Entry {
    pub raw: i64,
    pub variant: String,
    pub dbc_name: String,
}

pub struct Table {
    pub name: String,
    /// By raw value.
    pub entries: Vec<Entry>,
    /// `Message.Signal` of every signal that uses it.
    pub users: Vec<String>,
}

pub struct Plan<'c> {
    pub codec: &'c Codec,
    pub messages: Vec<Msg<'c>>,
    pub tables: Vec<Table>,
}

fn is_e2e_field(m: &MessageDef, index: usize) -> bool {
    m.e2e
        .is_some_and(|e| e.counter.index() == index || e.crc.index() == index)
}

fn is_flag(s: &SignalDef) -> bool {
    s.size == 1
        && !s.signed
        && s.factor == 1.0
        && s.offset == 0.0
        && s.value_table.iter().all(|&(raw, _)| raw == 0 || raw == 1)
}

fn sorted_table(s: &SignalDef) -> Vec<(i64, String)> {
    let mut t = s.value_table.clone();
    t.sort();
    t
}

impl<'c> Plan<'c> {
    pub fn new(codec: &'c Codec) -> Result<Self, GenError> {
        let mut type_names: HashSet<String> =
            RESERVED_TYPES.iter().map(|s| s.to_string()).collect();
        let mut messages = Vec::new();
        for m in codec.messages() {
            let def = m.def();
            let name = type_name(&def.name);
            if !type_names.insert(name.clone()) {
                return Err(GenError::Name(format!(
                    "message {}: its Rust name {name} is taken",
                    def.name
                )));
            }
            messages.push(Msg {
                def,
                type_name: name,
                consts: signal_consts(def)?,
                fields: Vec::new(),
            });
        }
        let mut network = HashSet::new();
        for (name, _) in codec.network_attributes() {
            if !network.insert(const_name(name)) {
                return Err(GenError::Name(format!(
                    "network attribute {name}: its constant {} is taken",
                    const_name(name)
                )));
            }
        }
        let tables = plan_tables(&mut messages, &mut type_names)?;
        for msg in &mut messages {
            msg.fields = fields(msg.def, &tables)?;
        }
        Ok(Self {
            codec,
            messages,
            tables,
        })
    }
}

fn signal_consts(def: &MessageDef) -> Result<Vec<String>, GenError> {
    let mut seen: HashSet<String> = RESERVED_CONSTS.iter().map(|s| s.to_string()).collect();
    let mut out = Vec::new();
    for s in &def.signals {
        let mut c = const_name(&s.name);
        if RESERVED_CONSTS.contains(&c.as_str()) {
            c.push_str("_SIGNAL");
        }
        if !seen.insert(c.clone()) {
            return Err(GenError::Name(format!(
                "message {}, signal {}: its constant {c} is taken",
                def.name, s.name
            )));
        }
        out.push(c);
    }
    Ok(out)
}

/// One table per distinct value table of the non-flag signals, named after what the
/// signals using it have in common.
fn plan_tables(
    messages: &mut [Msg<'_>],
    type_names: &mut HashSet<String>,
) -> Result<Vec<Table>, GenError> {
    let mut keys: Vec<Vec<(i64, String)>> = Vec::new();
    let mut users: Vec<Vec<(&MessageDef, &SignalDef)>> = Vec::new();
    for msg in messages.iter() {
        for (i, s) in msg.def.signals.iter().enumerate() {
            if s.value_table.is_empty() || is_flag(s) || is_e2e_field(msg.def, i) {
                continue;
            }
            check_entries_fit(msg.def, s)?;
            let key = sorted_table(s);
            match keys.iter().position(|k| *k == key) {
                Some(k) => users[k].push((msg.def, s)),
                None => {
                    keys.push(key);
                    users.push(vec![(msg.def, s)]);
                }
            }
        }
    }
    let mut tables = Vec::new();
    for (key, used_by) in keys.into_iter().zip(users) {
        let signal_names: Vec<&str> = used_by.iter().map(|(_, s)| s.name.as_str()).collect();
        let (first_msg, first) = used_by[0];
        let candidates = [
            common_name(&signal_names),
            Some(type_name(&first.name)),
            Some(type_name(&format!("{}_{}", first_msg.name, first.name))),
        ];
        let name = candidates
            .into_iter()
            .flatten()
            .find(|n| !type_names.contains(n))
            .ok_or_else(|| {
                GenError::Name(format!(
                    "value table of {}.{}: no free Rust name",
                    first_msg.name, first.name
                ))
            })?;
        type_names.insert(name.clone());
        tables.push(Table {
            name,
            entries: entries(&key),
            users: used_by
                .iter()
                .map(|(m, s)| format!("{}.{}", m.name, s.name))
                .collect(),
        });
    }
    Ok(tables)
}

fn check_entries_fit(m: &MessageDef, s: &SignalDef) -> Result<(), GenError> {
    let (lo, hi) = s.layout().raw_range();
    match s
        .value_table
        .iter()
        .find(|&&(raw, _)| !(lo..=hi).contains(&i128::from(raw)))
    {
        Some((raw, name)) => Err(GenError::Table(format!(
            "message {}, signal {}: entry {raw} {name:?} does not fit the field's {} bits",
            m.name, s.name, s.size
        ))),
        None => Ok(()),
    }
}

fn entries(key: &[(i64, String)]) -> Vec<Entry> {
    let mut used = HashSet::new();
    key.iter()
        .map(|(raw, dbc_name)| {
            let mut variant = type_name(dbc_name);
            if !used.insert(variant.clone()) {
                let suffix = raw.to_string().replace('-', "Minus");
                variant = type_name(&format!("{dbc_name}_{suffix}"));
                used.insert(variant.clone());
            }
            Entry {
                raw: *raw,
                variant,
                dbc_name: dbc_name.clone(),
            }
        })
        .collect()
}

fn fields(def: &MessageDef, tables: &[Table]) -> Result<Vec<Field>, GenError> {
    let mut seen = HashSet::new();
    let mut out = Vec::new();
    for (i, s) in def.signals.iter().enumerate() {
        if is_e2e_field(def, i) {
            continue;
        }
        let kind = if is_flag(s) {
            Kind::Flag
        } else if s.value_table.is_empty() {
            Kind::Float
        } else {
            let user = format!("{}.{}", def.name, s.name);
            let t = tables
                .iter()
                .position(|t| t.users.contains(&user))
                .ok_or_else(|| GenError::Table(format!("{user}: table not planned")))?;
            Kind::Enum(t)
        };
        let name = field_name(&s.name, &s.unit);
        if !seen.insert(name.clone()) {
            return Err(GenError::Name(format!(
                "message {}, signal {}: its field name {name} is taken",
                def.name, s.name
            )));
        }
        out.push(Field {
            signal: i,
            name,
            kind,
        });
    }
    Ok(out)
}
