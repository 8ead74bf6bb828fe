//! [`TickRecord`]: what one tick of a real-time run produced, the unit the sim thread hands
//! the writer (journal digest, phase tracker, series) and replay re-creates. It is
//! serialisable (serde), and its digest is a hash of its bytes ([`digest`]): every field is
//! covered without a list kept by hand.
//!
//! The plant's output types (crates/model) do not implement `Serialize`; `remote.rs` mirrors
//! them with serde's remote derive, checked field for field against the real types at build
//! time (a field added to the plant and not to the mirror is a build error).

pub mod digest;
mod remote;

use dct_model::{DriveLineInputs, DriveLineOutputs};
use dct_tcu::TcuOutputs;
use serde::Serialize;

pub use digest::{RecordDigest, FIELD_COUNT_MAX};

/// What one tick produced. The fields are in causal order (what the plant was given, what
/// the TCU said, what the plant did), so the first differing field of a replay names the
/// cause before its effects.
#[derive(Clone, Copy, Serialize)]
pub struct TickRecord {
    pub tick: u64,
    /// The plant's inputs over the tick: the commands in force and the driver.
    #[serde(with = "remote::DriveLineInputsDef")]
    pub inputs: DriveLineInputs,
    /// The TCU's status as the bench last received it (with the commands in force).
    pub tcu: TcuOutputs,
    /// The plant's outputs at the end of the tick.
    #[serde(with = "remote::DriveLineOutputsDef")]
    pub outputs: DriveLineOutputs,
}

impl TickRecord {
    /// The record's digest: FNV-1a 64 of its bytes, and a fingerprint per field.
    pub fn digest(&self) -> RecordDigest {
        RecordDigest::of(self)
    }

    /// The names of the record's fields, in the order of the fingerprints (array elements
    /// share their field's name: `outputs.mesh.x_m` covers every mesh).
    pub fn field_names() -> &'static [String] {
        digest::field_names()
    }
}
