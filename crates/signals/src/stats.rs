//! Counts of accepted and rejected frames, for run summaries.

use serde::Serialize;

use crate::codec::RxMessage;
use crate::error::DecodeError;

/// Running counts of [`crate::Codec::decode`] outcomes. Plain integers: the owner (one
/// thread) updates them, summaries serialise them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DecodeStats {
    pub accepted: u64,
    pub unknown_id: u64,
    pub wrong_length: u64,
    pub bad_crc: u64,
}

impl DecodeStats {
    /// Counts one decode result.
    pub fn record(&mut self, result: &Result<RxMessage, DecodeError>) {
        match result {
            Ok(_) => self.accepted += 1,
            Err(DecodeError::UnknownId { .. }) => self.unknown_id += 1,
            Err(DecodeError::WrongLength { .. }) => self.wrong_length += 1,
            Err(DecodeError::BadCrc { .. }) => self.bad_crc += 1,
        }
    }

    /// Frames rejected for any reason.
    pub fn rejected(&self) -> u64 {
        self.unknown_id + self.wrong_length + self.bad_crc
    }
}
