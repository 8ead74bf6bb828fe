//! What `dct-signals` makes of a DBC, for tools outside Rust (`scripts/check-dbc-tools`
//! compares it with cantools). Nothing here restates the DBC: every figure comes from the
//! codec that the bench uses.
//!
//! ```text
//! cargo run -q -p dct-signals --example dbc_dump -- [--dbc PATH] [dump | serve]
//! ```
//!
//! `dump` (default) prints one JSON object: the nodes and every message with its identifier,
//! length, transmitter, cycle time, send type, E2E definition and signals (start bit, size,
//! byte order, sign, factor, offset, the range the codec enforces, unit, receivers, value
//! table).
//!
//! `serve` reads requests from stdin, one a line, and answers each with one line, `ok ...`
//! or `err ...`:
//!
//! ```text
//! encode MSG COUNTER [SIGNAL=PHYSICAL ...]  -> ok HEXDATA flagged=N   (sealed: counter, CRC)
//! decode ID EXT HEXDATA                     -> ok MSG counter=C SIGNAL=PHYSICAL:RAW ...
//! crc MSG HEXDATA                           -> ok CRC                 (E2E CRC of the bytes)
//! ```
//!
//! `ID` is decimal or `0x` hex, `EXT` is 0 or 1; signals not named in `encode` stay 0; RAW is
//! the field's integer value (sign-extended for signed signals). Physical values print in
//! Rust's shortest round-trip form.

use std::io::{BufRead, Write};
use std::process::ExitCode;

use dct_signals::{Codec, Frame, MessageRef, SignalDef};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dbc_dump: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    let mut dbc = None;
    let mut mode = String::from("dump");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--dbc" => dbc = Some(args.next().ok_or("--dbc needs a path")?),
            "dump" | "serve" => mode = a,
            other => {
                return Err(format!(
                    "unknown argument {other:?} (see the file's header)"
                ))
            }
        }
    }
    let codec = match &dbc {
        Some(p) => Codec::from_path(p),
        None => Codec::embedded(),
    }
    .map_err(|e| e.to_string())?;
    match mode.as_str() {
        "dump" => {
            let mut out = std::io::stdout().lock();
            writeln!(out, "{}", dump(&codec)).map_err(|e| format!("stdout: {e}"))
        }
        _ => serve(&codec),
    }
}

/// A JSON string literal.
fn js(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if u32::from(c) < 0x20 => out.push_str(&format!("\\u{:04x}", u32::from(c))),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A JSON number: the codec refuses non-finite factors, offsets and ranges, so every value
/// printed here is finite; Rust's `{:?}` of a finite f64 is valid JSON and round-trips.
fn jn(v: f64) -> String {
    if v.is_finite() {
        format!("{v:?}")
    } else {
        "null".into()
    }
}

fn dump(codec: &Codec) -> String {
    let nodes: Vec<String> = codec.nodes().iter().map(|n| js(n)).collect();
    let messages: Vec<String> = codec.messages().map(|m| message_json(codec, m)).collect();
    format!(
        "{{\"nodes\":[{}],\"messages\":[\n{}\n]}}",
        nodes.join(","),
        messages.join(",\n")
    )
}

fn message_json(codec: &Codec, m: MessageRef<'_>) -> String {
    let d = m.def();
    let opt_u32 = |v: Option<u32>| v.map_or("null".into(), |v| v.to_string());
    let send_type = match &d.send_type {
        dct_signals::SendType::Cyclic => js("Cyclic"),
        dct_signals::SendType::Other(s) => js(s),
        dct_signals::SendType::Unspecified => "null".into(),
    };
    let e2e = match d.e2e {
        None => "null".into(),
        Some(e) => {
            let name = |h| codec.signal_def(h).map_or("null".into(), |s| js(&s.name));
            format!(
                "{{\"data_id\":{},\"counter\":{},\"crc\":{},\"crc_byte\":{}}}",
                e.data_id,
                name(e.counter),
                name(e.crc),
                e.crc_byte
            )
        }
    };
    let signals: Vec<String> = d.signals.iter().map(signal_json).collect();
    format!(
        "{{\"name\":{},\"id\":{},\"extended\":{},\"len\":{},\"fd\":{},\"transmitter\":{},\
         \"cycle_time_ms\":{},\"send_type\":{},\"e2e\":{},\"signals\":[{}]}}",
        js(&d.name),
        d.id,
        d.extended,
        d.len,
        d.is_fd(),
        d.transmitter.as_deref().map_or("null".into(), js),
        opt_u32(d.cycle_time_ms),
        send_type,
        e2e,
        signals.join(",")
    )
}

fn signal_json(s: &SignalDef) -> String {
    let receivers: Vec<String> = s.receivers.iter().map(|r| js(r)).collect();
    let table: Vec<String> = s
        .value_table
        .iter()
        .map(|(raw, name)| format!("[{raw},{}]", js(name)))
        .collect();
    format!(
        "\n  {{\"name\":{},\"start_bit\":{},\"size\":{},\"byte_order\":{},\"signed\":{},\
         \"factor\":{},\"offset\":{},\"min\":{},\"max\":{},\"lsb\":{},\"unit\":{},\
         \"receivers\":[{}],\"value_table\":[{}]}}",
        js(&s.name),
        s.start_bit,
        s.size,
        js(if s.is_intel() {
            "little_endian"
        } else {
            "big_endian"
        }),
        s.signed,
        jn(s.factor),
        jn(s.offset),
        jn(s.min),
        jn(s.max),
        jn(s.lsb()),
        js(&s.unit),
        receivers.join(","),
        table.join(",")
    )
}

fn serve(codec: &Codec) -> Result<(), String> {
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for line in stdin.lock().lines() {
        let line = line.map_err(|e| format!("stdin: {e}"))?;
        if line.trim().is_empty() {
            continue;
        }
        let answer = match request(codec, &line) {
            Ok(a) => format!("ok {a}"),
            Err(e) => format!("err {e}"),
        };
        writeln!(out, "{answer}").map_err(|e| format!("stdout: {e}"))?;
    }
    out.flush().map_err(|e| format!("stdout: {e}"))
}

fn hex_decode(s: &str) -> Result<Vec<u8>, String> {
    if !s.len().is_multiple_of(2) {
        return Err(format!("odd number of hex digits in {s:?}"));
    }
    (0..s.len())
        .step_by(2)
        .map(|i| {
            s.get(i..i + 2)
                .and_then(|b| u8::from_str_radix(b, 16).ok())
                .ok_or_else(|| format!("not hex: {s:?}"))
        })
        .collect()
}

fn hex_encode(b: &[u8]) -> String {
    b.iter().map(|b| format!("{b:02X}")).collect()
}

fn parse_id(s: &str) -> Result<u32, String> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u32::from_str_radix(h, 16),
        None => s.parse(),
    };
    r.map_err(|_| format!("not an identifier: {s:?}"))
}

/// The field value as an integer, sign-extended for signed signals.
fn raw_int(def: &SignalDef, raw: u64) -> i128 {
    let raw = i128::from(raw);
    if def.signed && def.size > 0 && (raw >> (def.size - 1)) & 1 == 1 {
        raw - (1i128 << def.size)
    } else {
        raw
    }
}

fn request(codec: &Codec, line: &str) -> Result<String, String> {
    let mut words = line.split_whitespace();
    let verb = words.next().unwrap_or_default();
    let mut next = |what: &str| words.next().ok_or(format!("{verb}: {what} missing"));
    match verb {
        "encode" => {
            let msg = codec.message(next("message")?).map_err(|e| e.to_string())?;
            let counter: u8 = next("counter")?
                .parse()
                .map_err(|_| "encode: counter is not 0..=255".to_string())?;
            let mut p = codec.payload(msg.handle());
            for kv in words {
                let (name, value) = kv
                    .split_once('=')
                    .ok_or(format!("encode: {kv:?} is not SIGNAL=VALUE"))?;
                let sig = msg.signal(name).map_err(|e| e.to_string())?;
                let v: f64 = value
                    .parse()
                    .map_err(|_| format!("encode: {value:?} is not a number"))?;
                codec.set(&mut p, sig, v);
            }
            let frame = codec.seal(&p, counter);
            Ok(format!(
                "{} flagged={}",
                hex_encode(frame.data()),
                p.flagged()
            ))
        }
        "decode" => {
            let id = parse_id(next("id")?)?;
            let extended = match next("ext")? {
                "0" => false,
                "1" => true,
                e => return Err(format!("decode: ext must be 0 or 1, not {e:?}")),
            };
            let data = hex_decode(next("data")?)?;
            let frame =
                Frame::new(id, extended, data.len() > 8, &data).map_err(|e| e.to_string())?;
            let rx = codec.decode(&frame).map_err(|e| e.to_string())?;
            let msg = codec
                .message_ref(rx.msg)
                .ok_or("decode: handle of another codec")?;
            let mut out = format!(
                "{} counter={}",
                msg.name(),
                rx.counter.map_or("-".into(), |c| c.to_string())
            );
            for (h, def) in msg.signals() {
                let raw = raw_int(def, codec.get_raw(frame.data(), h));
                out.push_str(&format!(
                    " {}={:?}:{raw}",
                    def.name,
                    codec.get(frame.data(), h)
                ));
            }
            Ok(out)
        }
        "crc" => {
            let msg = codec.message(next("message")?).map_err(|e| e.to_string())?;
            let data = hex_decode(next("data")?)?;
            let d = msg.def();
            if data.len() != usize::from(d.len) {
                return Err(format!(
                    "crc: {} bytes, {} has {}",
                    data.len(),
                    d.name,
                    d.len
                ));
            }
            let e2e = d
                .e2e
                .ok_or(format!("crc: {} is not E2E protected", d.name))?;
            let mut frame =
                Frame::new(d.id, d.extended, d.is_fd(), &data).map_err(|e| e.to_string())?;
            codec.write_crc(msg.handle(), &mut frame);
            Ok(codec.get_raw(frame.data(), e2e.crc).to_string())
        }
        other => Err(format!("unknown request {other:?}")),
    }
}
