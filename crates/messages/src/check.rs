//! The generated layer against a DBC parsed at run time by `dct-signals`: every message
//! and signal must agree in everything encode and decode rely on. Programs check the codec
//! they load at start (a `--dbc` file must describe the frames they were built for), and
//! the tests check the embedded DBC, so the two can never drift apart unnoticed.

use dct_signals::{Codec, MessageDef, SignalDef};

use crate::meta::{AttrValue, Layer, MessageMeta, SendType, SignalMeta};

/// How a codec differs from the generated layer; one line per difference.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "the DBC does not match the message layer built from {dbc} ({} difference(s); \
     rebuild after changing the DBC): {}",
    .differences.len(),
    .differences.join("; ")
)]
pub struct LayerMismatch {
    /// The DBC the layer was generated from.
    pub dbc: &'static str,
    pub differences: Vec<String>,
}

/// Every difference between `layer` and `codec`: nodes, network attributes, messages
/// (id, length, sender, cycle time, send type, E2E) and signals (field, scaling, range,
/// unit, receivers, value table).
pub fn check_layer(codec: &Codec, layer: &Layer) -> Result<(), LayerMismatch> {
    let mut diff = Vec::new();
    let nodes: Vec<&str> = codec.nodes().iter().map(String::as_str).collect();
    if nodes != layer.nodes {
        diff.push(format!("nodes {nodes:?}, built for {:?}", layer.nodes));
    }
    check_network(codec, layer, &mut diff);
    for m in codec.messages() {
        if layer.message(m.name()).is_none() {
            diff.push(format!("message {} is not in the built layer", m.name()));
        }
    }
    for meta in layer.messages {
        match codec.message(meta.name) {
            Ok(m) => check_message(m.def(), meta, &mut diff),
            Err(_) => diff.push(format!("message {} is missing from the DBC", meta.name)),
        }
    }
    if diff.is_empty() {
        Ok(())
    } else {
        Err(LayerMismatch {
            dbc: layer.source,
            differences: diff,
        })
    }
}

fn check_network(codec: &Codec, layer: &Layer, diff: &mut Vec<String>) {
    use dct_signals::AttrValue as Rt;
    let same = |(n, v): &(String, Rt), (bn, bv): &(&str, AttrValue)| {
        n == bn
            && match (v, bv) {
                (Rt::Int(a), AttrValue::Int(b)) => a == b,
                (Rt::Float(a), AttrValue::Float(b)) => a.to_bits() == b.to_bits(),
                (Rt::Str(a), AttrValue::Str(b)) => a == b,
                _ => false,
            }
    };
    let runtime = codec.network_attributes();
    if runtime.len() != layer.network.len()
        || !runtime.iter().zip(layer.network).all(|(a, b)| same(a, b))
    {
        diff.push(format!(
            "network attributes {runtime:?}, built for {:?}",
            layer.network
        ));
    }
}

fn check_message(d: &MessageDef, m: &MessageMeta, diff: &mut Vec<String>) {
    let mut field = |what: &str, got: String, built: String| {
        if got != built {
            diff.push(format!(
                "message {}: {what} {got}, built for {built}",
                m.name
            ));
        }
    };
    field("id", format!("0x{:X}", d.id), format!("0x{:X}", m.id));
    field("extended", d.extended.to_string(), m.extended.to_string());
    field("length", d.len.to_string(), m.len.to_string());
    field(
        "transmitter",
        format!("{:?}", d.transmitter),
        format!("{:?}", m.transmitter),
    );
    field(
        "cycle time (ms)",
        format!("{:?}", d.cycle_time_ms),
        format!("{:?}", m.cycle_time_ms),
    );
    let send_type = match &d.send_type {
        dct_signals::SendType::Cyclic => "Cyclic".to_string(),
        dct_signals::SendType::Other(s) => s.clone(),
        dct_signals::SendType::Unspecified => "unspecified".to_string(),
    };
    let built_send_type = match m.send_type {
        SendType::Cyclic => "Cyclic",
        SendType::Other(s) => s,
        SendType::Unspecified => "unspecified",
    };
    field("send type", send_type, built_send_type.to_string());
    let e2e = d.e2e.map(|e| {
        let name = |h: dct_signals::SignalHandle| {
            d.signals
                .get(h.index())
                .map_or("?", |s: &SignalDef| s.name.as_str())
        };
        (e.data_id, name(e.counter), name(e.crc), e.layout)
    });
    let built_e2e = m
        .e2e
        .map(|e| (e.layout.data_id, e.counter_signal, e.crc_signal, e.layout));
    field("E2E", format!("{e2e:?}"), format!("{built_e2e:?}"));
    let names: Vec<&str> = d.signals.iter().map(|s| s.name.as_str()).collect();
    let built: Vec<&str> = m.signals.iter().map(|s| s.name).collect();
    if names != built {
        diff.push(format!(
            "message {}: signals {names:?}, built for {built:?}",
            m.name
        ));
        return;
    }
    for (s, b) in d.signals.iter().zip(m.signals) {
        check_signal(m.name, s, b, diff);
    }
}

fn check_signal(msg: &str, s: &SignalDef, b: &SignalMeta, diff: &mut Vec<String>) {
    let mut field = |what: &str, got: String, built: String| {
        if got != built {
            diff.push(format!(
                "message {msg}, signal {}: {what} {got}, built for {built}",
                s.name
            ));
        }
    };
    let l = s.layout();
    let bl = b.layout;
    field(
        "start bit",
        l.start_bit.to_string(),
        bl.start_bit.to_string(),
    );
    field("length", l.size.to_string(), bl.size.to_string());
    field(
        "byte order",
        format!("{:?}", l.order),
        format!("{:?}", bl.order),
    );
    field("signed", l.signed.to_string(), bl.signed.to_string());
    // Bit patterns: the generated constants must be the parsed numbers exactly.
    for (what, got, built) in [
        ("factor", l.factor, bl.factor),
        ("offset", l.offset, bl.offset),
        ("min", l.min, bl.min),
        ("max", l.max, bl.max),
    ] {
        field(what, format!("{got:?}"), format!("{built:?}"));
    }
    field("unit", format!("{:?}", s.unit), format!("{:?}", b.unit));
    field(
        "receivers",
        format!("{:?}", s.receivers),
        format!("{:?}", b.receivers),
    );
    let mut table: Vec<(i64, &str)> = s
        .value_table
        .iter()
        .map(|(r, n)| (*r, n.as_str()))
        .collect();
    table.sort_unstable();
    field(
        "value table",
        format!("{table:?}"),
        format!("{:?}", b.values),
    );
}
