//! Where a signal sits in a payload and how its raw value scales, as plain `Copy` data that
//! can live in a `const`: the one implementation of raw <-> physical and of the E2E counter
//! and CRC, used by the [`crate::Codec`] at run time and by code generated from the DBC.

use crate::bits::{self, Order};
use crate::crc::e2e_crc;

/// Byte order of a signal: Intel (`@1`, little-endian) or Motorola (`@0`, big-endian).
pub type ByteOrder = Order;

/// How an encoded value relates to the signal's range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Range {
    InRange,
    /// Outside the signal's range: the nearest limit was sent.
    Clamped,
    /// NaN: the signal's minimum was sent.
    NotANumber,
    /// The handle belongs to another message (or codec): nothing was written.
    BadHandle,
}

impl Range {
    /// The value was not sent as given.
    pub fn is_flagged(self) -> bool {
        self != Range::InRange
    }
}

/// One signal's field and scaling: everything encode and decode need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SignalLayout {
    pub start_bit: u32,
    /// Field width, 1..=64 bits.
    pub size: u32,
    pub order: ByteOrder,
    pub signed: bool,
    pub factor: f64,
    pub offset: f64,
    /// Physical minimum enforced on encode: the DBC's, or the raw range's when the DBC
    /// gives `[0|0]`.
    pub min: f64,
    /// Physical maximum enforced on encode.
    pub max: f64,
}

fn mask(size: u32) -> u64 {
    if size >= 64 {
        u64::MAX
    } else {
        (1u64 << size) - 1
    }
}

impl SignalLayout {
    /// Smallest and largest raw value the field holds (two's complement when signed).
    pub const fn raw_range(&self) -> (i128, i128) {
        if self.signed {
            (-(1i128 << (self.size - 1)), (1i128 << (self.size - 1)) - 1)
        } else {
            (0, (1i128 << self.size) - 1)
        }
    }

    /// One least significant bit, in physical units.
    pub fn lsb(&self) -> f64 {
        self.factor.abs()
    }

    /// Physical value of a raw field value (the low `size` bits of `raw`).
    pub fn to_physical(&self, raw: u64) -> f64 {
        self.raw_number(raw) as f64 * self.factor + self.offset
    }

    /// The field's integer value: sign-extended when the signal is signed.
    pub fn raw_number(&self, raw: u64) -> i128 {
        if self.signed {
            i128::from(bits::sign_extend(raw, self.size))
        } else {
            i128::from(raw & mask(self.size))
        }
    }

    /// Raw field value for a physical one, clamped to the signal's range, never wrapped.
    pub fn to_raw(&self, physical: f64) -> (u64, Range) {
        if physical.is_nan() {
            let (raw, _) = self.to_raw(self.min);
            return (raw, Range::NotANumber);
        }
        let clamped_phys = physical.clamp(self.min, self.max);
        let mut range = if clamped_phys == physical {
            Range::InRange
        } else {
            Range::Clamped
        };
        // Float-to-int `as` saturates, so huge values cannot wrap here.
        let raw = ((clamped_phys - self.offset) / self.factor).round() as i128;
        let (raw_min, raw_max) = self.raw_range();
        let raw_clamped = raw.clamp(raw_min, raw_max);
        if raw_clamped != raw {
            range = Range::Clamped;
        }
        ((raw_clamped as u64) & mask(self.size), range)
    }

    /// The raw field value (unsigned, low `size` bits). Bytes past `data` read as zero.
    pub fn read_raw(&self, data: &[u8]) -> u64 {
        bits::read(data, self.order, self.start_bit, self.size)
    }

    /// Writes the low `size` bits of `raw`; other bits are left as they are.
    pub fn write_raw(&self, data: &mut [u8], raw: u64) {
        bits::write(data, self.order, self.start_bit, self.size, raw);
    }

    /// The physical value in `data`.
    pub fn decode(&self, data: &[u8]) -> f64 {
        self.to_physical(self.read_raw(data))
    }

    /// Writes a physical value. Out of range: clamped and flagged, never wrapped.
    pub fn encode(&self, data: &mut [u8], physical: f64) -> Range {
        let (raw, range) = self.to_raw(physical);
        self.write_raw(data, raw);
        range
    }
}

/// A received CRC that is not the one computed over the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CrcMismatch {
    pub received: u8,
    pub computed: u8,
}

/// E2E protection of one message (AUTOSAR profile 1 style): data ID, alive counter, CRC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct E2eLayout {
    pub data_id: u16,
    pub counter: SignalLayout,
    /// One whole byte (checked when the DBC is loaded).
    pub crc: SignalLayout,
}

impl E2eLayout {
    /// Payload byte that holds the CRC.
    pub const fn crc_byte(&self) -> usize {
        (self.crc.start_bit / 8) as usize
    }

    /// The CRC the frame should carry: over the data ID and every other payload byte.
    pub fn crc_of(&self, data: &[u8]) -> u8 {
        e2e_crc(self.data_id, data, self.crc_byte())
    }

    /// Writes the CRC over the payload as it is now.
    pub fn write_crc(&self, data: &mut [u8]) {
        let crc = self.crc_of(data);
        self.crc.write_raw(data, u64::from(crc));
    }

    /// Writes the alive counter, then the CRC over the final payload.
    pub fn seal(&self, data: &mut [u8], counter: u8) {
        self.counter.write_raw(data, u64::from(counter));
        self.write_crc(data);
    }

    /// The alive counter in `data`.
    pub fn counter_of(&self, data: &[u8]) -> u8 {
        self.counter.read_raw(data) as u8
    }

    /// The alive counter when the CRC is right.
    pub fn check(&self, data: &[u8]) -> Result<u8, CrcMismatch> {
        let computed = self.crc_of(data);
        let received = self.crc.read_raw(data) as u8;
        if computed != received {
            return Err(CrcMismatch { received, computed });
        }
        Ok(self.counter_of(data))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEED: SignalLayout = SignalLayout {
        start_bit: 16,
        size: 16,
        order: Order::Intel,
        signed: true,
        factor: 0.5,
        offset: 0.0,
        min: -16000.0,
        max: 16000.0,
    };

    #[test]
    fn clamps_flags_and_sign_extends() {
        let mut d = [0u8; 8];
        assert_eq!(SPEED.encode(&mut d, -12.5), Range::InRange);
        assert_eq!(SPEED.read_raw(&d), 0xFFE7);
        assert_eq!(SPEED.raw_number(SPEED.read_raw(&d)), -25);
        assert_eq!(SPEED.decode(&d), -12.5);
        assert_eq!(SPEED.encode(&mut d, 1e9), Range::Clamped);
        assert_eq!(SPEED.decode(&d), 16000.0);
        assert_eq!(SPEED.encode(&mut d, f64::NAN), Range::NotANumber);
        assert_eq!(SPEED.decode(&d), -16000.0);
        assert_eq!(SPEED.raw_range(), (-32768, 32767));
    }

    #[test]
    fn seal_and_check_agree_and_catch_a_flipped_bit() {
        let byte = |start_bit, size| SignalLayout {
            start_bit,
            size,
            signed: false,
            factor: 1.0,
            min: 0.0,
            max: 255.0,
            ..SPEED
        };
        let e2e = E2eLayout {
            data_id: 0x1120,
            counter: byte(8, 4),
            crc: byte(0, 8),
        };
        let mut d = [0u8, 0, 3, 4, 5, 6, 7, 8];
        e2e.seal(&mut d, 9);
        assert_eq!(e2e.check(&d), Ok(9));
        d[5] ^= 0x10;
        assert!(e2e.check(&d).is_err());
    }
}
