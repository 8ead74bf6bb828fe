//! Reading and writing one field of a generated struct: an analog value (f64), a flag
//! (bool) or a value-table entry (enum). The generated code calls these, so each rule
//! (clamp and count, unknown raw value = invalid) is written once.

use crate::message::{Quality, ValueEnum};
use crate::meta::SignalMeta;

/// Writes a physical value; 1 when it was clamped (or NaN), else 0.
pub fn write_f64(data: &mut [u8], s: &SignalMeta, physical: f64) -> u16 {
    u16::from(s.layout.encode(data, physical).is_flagged())
}

/// Reads a physical value, clamped to the DBC range (a clamp is counted in `q`).
pub fn read_f64(data: &[u8], s: &SignalMeta, q: &mut Quality) -> f64 {
    let v = s.layout.decode(data);
    let (min, max) = (s.layout.min, s.layout.max);
    if v < min || v > max {
        q.clamped = q.clamped.saturating_add(1);
    }
    v.clamp(min, max)
}

pub fn write_bool(data: &mut [u8], s: &SignalMeta, on: bool) {
    s.layout.write_raw(data, u64::from(on));
}

/// A 1-bit flag; a value the flag's table (if it has one) does not name makes `q` invalid.
pub fn read_bool(data: &[u8], s: &SignalMeta, q: &mut Quality) -> bool {
    let raw = s.layout.read_raw(data);
    if !s.values.is_empty() && !s.values.iter().any(|&(r, _)| r as u64 == raw) {
        q.invalid = true;
    }
    raw != 0
}

pub fn write_enum<E: ValueEnum>(data: &mut [u8], s: &SignalMeta, value: E) {
    // Two's complement, cut to the field's width (negative entries of signed fields).
    s.layout.write_raw(data, value.raw() as u64);
}

/// The entry the field holds; the enum's default and `q` invalid for a raw value the
/// table does not name.
pub fn read_enum<E: ValueEnum>(data: &[u8], s: &SignalMeta, q: &mut Quality) -> E {
    let raw = s.layout.raw_number(s.layout.read_raw(data));
    match i64::try_from(raw).ok().and_then(E::from_raw) {
        Some(e) => e,
        None => {
            q.invalid = true;
            E::default()
        }
    }
}

/// The physical value of a table entry (its raw value scaled), as the runtime codec's
/// `enum_value` gives it.
pub fn enum_physical<E: ValueEnum>(s: &SignalMeta, value: E) -> f64 {
    value.raw() as f64 * s.layout.factor + s.layout.offset
}

/// Sets `value` to the entry whose physical value is `physical`; `false` if none is.
pub fn set_enum<E: ValueEnum>(s: &SignalMeta, value: &mut E, physical: f64) -> bool {
    let found = E::ENTRIES
        .iter()
        .filter_map(|&(raw, _)| E::from_raw(raw))
        .find(|&e| (enum_physical(s, e) - physical).abs() <= 1e-9 * physical.abs().max(1.0));
    if let Some(e) = found {
        *value = e;
    }
    found.is_some()
}

/// Sets a flag from 0 or 1; `false` for anything else.
pub fn set_bool(value: &mut bool, physical: f64) -> bool {
    match physical {
        0.0 => *value = false,
        1.0 => *value = true,
        _ => return false,
    }
    true
}

pub fn bool_physical(on: bool) -> f64 {
    f64::from(u8::from(on))
}
