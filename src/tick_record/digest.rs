//! The digest of a [`TickRecord`]: a hash of its bytes, and a fingerprint per field.
//!
//! **The bytes** are the record's serde serialisation in a fixed binary form, the same as
//! bincode 1.x with fixed-width integers: fields in declaration order without names, arrays
//! element by element without a length, integers and floats little-endian at their width
//! (floats by their IEEE-754 bits, so -0.0 and every NaN payload count), `bool` one byte,
//! enum variants as their `u32` index. **The hash** is FNV-1a 64: stable across Rust
//! releases and platforms (unlike `DefaultHasher`); not cryptographic, which a self-check
//! does not need.
//!
//! **The fingerprints** name the first differing field when a replay does not match: one
//! byte per field (the FNV-1a 64 of that field's bytes, folded to 8 bits), where a field is
//! a leaf of the record with array indices dropped (`outputs.mesh.x_m` covers all meshes).
//! A differing field shows in its fingerprint 255 times in 256.
//!
//! The serialiser writes straight into the hashes: it allocates nothing per record.

use super::TickRecord;
use serde::ser::{self, Impossible, Serialize};
use std::sync::OnceLock;

/// Most fields a record may have (the run-up's has about 55).
pub const FIELD_COUNT_MAX: usize = 128;
/// Deepest nesting of structs and arrays the serialiser follows.
const DEPTH_MAX: usize = 8;

/// FNV-1a, 64 bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Fnv(u64);

impl Fnv {
    const START: Fnv = Fnv(0xcbf2_9ce4_8422_2325);
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// The 64 bits folded to 8.
    fn fold8(self) -> u8 {
        let h = self.0;
        let h = h ^ (h >> 32);
        let h = h ^ (h >> 16);
        (h ^ (h >> 8)) as u8
    }
}

/// A record's digest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordDigest {
    /// FNV-1a 64 of every byte of the record.
    pub whole: u64,
    /// One fingerprint per field ([`TickRecord::field_names`]); the rest 0.
    pub fields: [u8; FIELD_COUNT_MAX],
    pub field_count: usize,
}

impl RecordDigest {
    /// The digest of `record`.
    pub fn of(record: &TickRecord) -> RecordDigest {
        let mut sink = Sink::new(None);
        record
            .serialize(&mut sink)
            .expect("a TickRecord has only numbers, bools, unit variants, arrays and structs");
        sink.finish()
    }

    /// The fingerprints in use.
    pub fn fingerprints(&self) -> &[u8] {
        &self.fields[..self.field_count]
    }

    /// Index of the first field whose fingerprint differs from `other`'s.
    pub fn first_differing_field(&self, other_fingerprints: &[u8]) -> Option<usize> {
        self.fingerprints()
            .iter()
            .zip(other_fingerprints)
            .position(|(a, b)| a != b)
    }
}

/// The record's field names, in fingerprint order (computed once).
pub fn field_names() -> &'static [String] {
    static NAMES: OnceLock<Vec<String>> = OnceLock::new();
    NAMES.get_or_init(|| {
        let mut names = Vec::new();
        let mut sink = Sink::new(Some(&mut names));
        TickRecord {
            tick: 0,
            outputs: Default::default(),
            tcu: Default::default(),
            inputs: Default::default(),
        }
        .serialize(&mut sink)
        .expect("a TickRecord serialises");
        names
    })
}

/// What the serialiser writes into.
struct Sink<'a> {
    whole: Fnv,
    fields: [Fnv; FIELD_COUNT_MAX],
    /// Index of the next leaf field.
    next: usize,
    /// Open arrays: the field index each element starts at, and the furthest one reached.
    tuple_start: [usize; DEPTH_MAX],
    tuple_end: [usize; DEPTH_MAX],
    tuples: usize,
    /// Names of the open struct fields (for `names`).
    path: [&'static str; DEPTH_MAX],
    depth: usize,
    /// Filled with each field's dotted path on its first visit, when given.
    names: Option<&'a mut Vec<String>>,
}

impl<'a> Sink<'a> {
    fn new(names: Option<&'a mut Vec<String>>) -> Self {
        Sink {
            whole: Fnv::START,
            fields: [Fnv::START; FIELD_COUNT_MAX],
            next: 0,
            tuple_start: [0; DEPTH_MAX],
            tuple_end: [0; DEPTH_MAX],
            tuples: 0,
            path: [""; DEPTH_MAX],
            depth: 0,
            names,
        }
    }

    fn leaf(&mut self, bytes: &[u8]) -> Result<(), Error> {
        if self.next >= FIELD_COUNT_MAX {
            return Err(Error("more fields than FIELD_COUNT_MAX"));
        }
        self.whole.bytes(bytes);
        self.fields[self.next].bytes(bytes);
        if let Some(names) = self.names.as_deref_mut() {
            if names.len() == self.next {
                names.push(self.path[..self.depth].join("."));
            }
        }
        self.next += 1;
        Ok(())
    }

    fn finish(self) -> RecordDigest {
        let mut fields = [0u8; FIELD_COUNT_MAX];
        for (f, h) in fields.iter_mut().zip(&self.fields[..self.next]) {
            *f = h.fold8();
        }
        RecordDigest {
            whole: self.whole.0,
            fields,
            field_count: self.next,
        }
    }
}

/// Why a value cannot be digested (a type a tick record does not have).
#[derive(Debug)]
pub struct Error(&'static str);

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

impl std::error::Error for Error {}

impl ser::Error for Error {
    fn custom<T: std::fmt::Display>(_msg: T) -> Self {
        Error("serialisation error")
    }
}

macro_rules! le {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, v: $t) -> Result<(), Error> {
            self.leaf(&v.to_le_bytes())
        })*
    };
}

macro_rules! unsupported {
    ($($name:ident: $t:ty),*) => {
        $(fn $name(self, _v: $t) -> Result<(), Error> {
            Err(Error(concat!("a tick record has no ", stringify!($t))))
        })*
    };
}

impl ser::Serializer for &mut Sink<'_> {
    type Ok = ();
    type Error = Error;
    type SerializeSeq = Impossible<(), Error>;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Impossible<(), Error>;
    type SerializeTupleVariant = Impossible<(), Error>;
    type SerializeMap = Impossible<(), Error>;
    type SerializeStruct = Self;
    type SerializeStructVariant = Impossible<(), Error>;

    le!(serialize_i8: i8, serialize_i16: i16, serialize_i32: i32, serialize_i64: i64,
        serialize_u8: u8, serialize_u16: u16, serialize_u32: u32, serialize_u64: u64);
    unsupported!(serialize_char: char, serialize_str: &str, serialize_bytes: &[u8]);

    fn serialize_bool(self, v: bool) -> Result<(), Error> {
        self.leaf(&[u8::from(v)])
    }
    fn serialize_f32(self, v: f32) -> Result<(), Error> {
        self.leaf(&v.to_bits().to_le_bytes())
    }
    fn serialize_f64(self, v: f64) -> Result<(), Error> {
        self.leaf(&v.to_bits().to_le_bytes())
    }
    fn serialize_none(self) -> Result<(), Error> {
        Err(Error("a tick record has no Option"))
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _v: &T) -> Result<(), Error> {
        Err(Error("a tick record has no Option"))
    }
    fn serialize_unit(self) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), Error> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _name: &'static str,
        index: u32,
        _variant: &'static str,
    ) -> Result<(), Error> {
        self.leaf(&index.to_le_bytes())
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _name: &'static str,
        v: &T,
    ) -> Result<(), Error> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _v: &T,
    ) -> Result<(), Error> {
        Err(Error("a tick record has no data-carrying enum"))
    }
    fn serialize_seq(self, _len: Option<usize>) -> Result<Self::SerializeSeq, Error> {
        Err(Error("a tick record has no variable-length sequence"))
    }
    fn serialize_tuple(self, _len: usize) -> Result<Self, Error> {
        if self.tuples == DEPTH_MAX {
            return Err(Error("arrays nested too deep"));
        }
        self.tuple_start[self.tuples] = self.next;
        self.tuple_end[self.tuples] = self.next;
        self.tuples += 1;
        Ok(self)
    }
    fn serialize_tuple_struct(
        self,
        _name: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleStruct, Error> {
        Err(Error("a tick record has no tuple struct"))
    }
    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(Error("a tick record has no data-carrying enum"))
    }
    fn serialize_map(self, _len: Option<usize>) -> Result<Self::SerializeMap, Error> {
        Err(Error("a tick record has no map"))
    }
    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<Self, Error> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(Error("a tick record has no data-carrying enum"))
    }
}

/// Array elements share their fields: each element starts at the array's first field index.
impl ser::SerializeTuple for &mut Sink<'_> {
    type Ok = ();
    type Error = Error;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Error> {
        let open = self.tuples - 1;
        self.next = self.tuple_start[open];
        v.serialize(&mut **self)?;
        self.tuple_end[open] = self.tuple_end[open].max(self.next);
        Ok(())
    }
    fn end(self) -> Result<(), Error> {
        self.tuples -= 1;
        self.next = self.tuple_end[self.tuples];
        Ok(())
    }
}

impl ser::SerializeStruct for &mut Sink<'_> {
    type Ok = ();
    type Error = Error;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Error> {
        if self.depth == DEPTH_MAX {
            return Err(Error("structs nested too deep"));
        }
        self.path[self.depth] = key;
        self.depth += 1;
        let r = v.serialize(&mut **self);
        self.depth -= 1;
        r
    }
    fn end(self) -> Result<(), Error> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::tick_record::TickRecord;

    fn record() -> TickRecord {
        let mut r = TickRecord {
            tick: 7,
            outputs: Default::default(),
            tcu: Default::default(),
            inputs: Default::default(),
        };
        r.outputs.speed_rad_s[3] = 12.5;
        r.outputs.mesh[2].x_m = 1e-5;
        r
    }

    fn index_of(name: &str) -> usize {
        TickRecord::field_names()
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no field {name}: {:?}", TickRecord::field_names()))
    }

    #[test]
    fn every_field_has_a_name_and_the_fields_the_old_digest_missed_are_in() {
        let names = TickRecord::field_names();
        assert_eq!(names.len(), record().digest().field_count);
        for n in [
            "tick",
            "outputs.time_s",
            "outputs.speed_rad_s",
            "outputs.mesh.x_m",
            "outputs.mesh.impact_speed2_sum_m2_s2",
            "outputs.energy.conservative_work_j",
            "tcu.phase",
            "tcu.sync.fork_force_n",
            "inputs.synchro.target_gear",
            "inputs.torque_reduction_nm",
        ] {
            index_of(n);
        }
        let mut sorted = names.to_vec();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len(), "each field once: {names:?}");
    }

    #[test]
    fn a_one_ulp_change_anywhere_changes_the_digest_and_names_its_field() {
        let a = record().digest();
        assert_eq!(a, record().digest(), "deterministic");
        type Change = fn(&mut TickRecord);
        let cases: [(&str, Change); 5] = [
            ("outputs.speed_rad_s", |r| {
                r.outputs.speed_rad_s[17] = f64::from_bits(r.outputs.speed_rad_s[17].to_bits() + 1)
            }),
            ("outputs.mesh.impact_speed2_sum_m2_s2", |r| {
                r.outputs.mesh[7].impact_speed2_sum_m2_s2 = 1e-300
            }),
            ("outputs.energy.conservative_work_j", |r| {
                r.outputs.energy.conservative_work_j = -0.0
            }),
            ("tcu.phase", |r| r.tcu.phase = dct_tcu::ShiftPhase::Inertia),
            ("inputs.pedal", |r| r.inputs.pedal = 0.25),
        ];
        for (field, change) in cases {
            let mut r = record();
            change(&mut r);
            let b = r.digest();
            assert_ne!(b.whole, a.whole, "{field}");
            assert_eq!(
                a.first_differing_field(b.fingerprints()),
                Some(index_of(field)),
                "{field}"
            );
        }
    }
}
