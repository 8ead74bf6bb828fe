//! Raw bit fields inside a payload, in the two DBC byte orders.
//!
//! Intel (`@1`): `start` is the least significant bit, bits counted LSB-first across
//! increasing bytes. Motorola (`@0`): `start` is the most significant bit in the DBC's
//! "sawtooth" numbering (bit 7 of byte 0 is 7, bit 0 of byte 1 is 8); the field runs
//! towards bit 0 of that byte and continues at bit 7 of the next byte.
//! Bytes missing from a short buffer read as zero and are not written: these functions
//! never panic, whatever the arguments.

/// Byte order of a signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Order {
    Intel,
    Motorola,
}

fn mask(bits: u32) -> u64 {
    if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    }
}

/// Reads `size` (1..=64) bits as an unsigned raw value.
pub fn read(data: &[u8], order: Order, start: u32, size: u32) -> u64 {
    let byte_at = |i: usize| u64::from(data.get(i).copied().unwrap_or(0));
    let mut value = 0u64;
    let mut remaining = size.min(64);
    match order {
        Order::Intel => {
            let mut bit = start as usize;
            let mut got = 0u32;
            while remaining > 0 {
                let off = (bit % 8) as u32;
                let take = (8 - off).min(remaining);
                let chunk = (byte_at(bit / 8) >> off) & mask(take);
                value |= chunk << got;
                got += take;
                remaining -= take;
                bit += take as usize;
            }
        }
        Order::Motorola => {
            let mut byte = (start / 8) as usize;
            let mut hi = start % 8;
            while remaining > 0 {
                let take = (hi + 1).min(remaining);
                let lo = hi + 1 - take;
                let chunk = (byte_at(byte) >> lo) & mask(take);
                value = if take >= 64 {
                    chunk
                } else {
                    (value << take) | chunk
                };
                remaining -= take;
                byte += 1;
                hi = 7;
            }
        }
    }
    value
}

/// Writes the low `size` (1..=64) bits of `value`; other bits are left as they are.
pub fn write(data: &mut [u8], order: Order, start: u32, size: u32, value: u64) {
    let size = size.min(64);
    let mut put = |i: usize, off: u32, take: u32, chunk: u64| {
        if let Some(b) = data.get_mut(i) {
            let m = (mask(take) << off) as u8;
            *b = (*b & !m) | (((chunk & mask(take)) << off) as u8 & m);
        }
    };
    match order {
        Order::Intel => {
            let mut bit = start as usize;
            let mut done = 0u32;
            while done < size {
                let off = (bit % 8) as u32;
                let take = (8 - off).min(size - done);
                put(bit / 8, off, take, value >> done);
                done += take;
                bit += take as usize;
            }
        }
        Order::Motorola => {
            let mut byte = (start / 8) as usize;
            let mut hi = start % 8;
            let mut remaining = size;
            while remaining > 0 {
                let take = (hi + 1).min(remaining);
                let lo = hi + 1 - take;
                // The next `take` most significant of the remaining bits.
                let shift = remaining - take;
                let chunk = if shift >= 64 { 0 } else { value >> shift };
                put(byte, lo, take, chunk);
                remaining -= take;
                byte += 1;
                hi = 7;
            }
        }
    }
}

/// Number of payload bytes the field needs (index of its last byte + 1).
pub fn bytes_needed(order: Order, start: u32, size: u32) -> usize {
    match order {
        Order::Intel => ((start + size).div_ceil(8)) as usize,
        Order::Motorola => {
            let first_byte = start / 8;
            let in_first = start % 8 + 1;
            let rest = size.saturating_sub(in_first);
            (first_byte + 1 + rest.div_ceil(8)) as usize
        }
    }
}

/// Sign-extends the low `size` bits of `raw`.
pub fn sign_extend(raw: u64, size: u32) -> i64 {
    if size == 0 || size >= 64 {
        return raw as i64;
    }
    let shift = 64 - size;
    ((raw << shift) as i64) >> shift
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intel_matches_a_hand_layout() {
        // 12 bits from bit 4: low nibble of the value in the high nibble of byte 0.
        let mut d = [0u8; 8];
        write(&mut d, Order::Intel, 4, 12, 0xABC);
        assert_eq!(d[..2], [0xC0, 0xAB]);
        assert_eq!(read(&d, Order::Intel, 4, 12), 0xABC);
    }

    #[test]
    fn motorola_matches_a_hand_layout() {
        // Classic big-endian 16-bit signal: start bit 7 (MSB of byte 0), bytes 0..2.
        let mut d = [0u8; 8];
        write(&mut d, Order::Motorola, 7, 16, 0x1234);
        assert_eq!(d[..2], [0x12, 0x34]);
        assert_eq!(read(&d, Order::Motorola, 7, 16), 0x1234);
        // 12 bits starting at bit 3 of byte 0: 4 bits there, 8 bits in byte 1.
        let mut d = [0u8; 8];
        write(&mut d, Order::Motorola, 3, 12, 0xABC);
        assert_eq!(d[..2], [0x0A, 0xBC]);
        assert_eq!(bytes_needed(Order::Motorola, 3, 12), 2);
    }

    #[test]
    fn writes_leave_neighbours_alone() {
        let mut d = [0xFFu8; 8];
        write(&mut d, Order::Intel, 10, 3, 0);
        assert_eq!(d[1], 0b1110_0011);
        assert_eq!(d[0], 0xFF);
        write(&mut d, Order::Intel, 0, 64, 0x0102_0304_0506_0708);
        assert_eq!(read(&d, Order::Intel, 0, 64), 0x0102_0304_0506_0708);
    }

    #[test]
    fn short_buffers_neither_panic_nor_write() {
        let mut d = [0u8; 2];
        write(&mut d, Order::Intel, 12, 16, 0xFFFF);
        assert_eq!(d, [0x00, 0xF0]);
        assert_eq!(read(&d, Order::Intel, 12, 16), 0xF);
        assert_eq!(read(&[], Order::Motorola, 500, 64), 0);
    }

    #[test]
    fn sign_extension() {
        assert_eq!(sign_extend(0xFFF, 12), -1);
        assert_eq!(sign_extend(0x7FF, 12), 2047);
        assert_eq!(sign_extend(0x800, 12), -2048);
    }
}
