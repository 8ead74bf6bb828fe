//! CRC-8 SAE J1850 and the E2E (AUTOSAR profile 1 style) frame CRC.

use crc::{Crc, CRC_8_SAE_J1850};

/// CRC-8 SAE J1850: polynomial 0x1D, init 0xFF, final XOR 0xFF, no reflection.
const J1850: Crc<u8> = Crc::<u8>::new(&CRC_8_SAE_J1850);

/// CRC-8 SAE J1850 of `bytes`.
pub fn crc8_j1850(bytes: &[u8]) -> u8 {
    J1850.checksum(bytes)
}

/// E2E CRC of a frame: over the 16-bit data ID, low byte first, then every payload byte
/// except the CRC's own (profile 1, data ID mode "both bytes").
pub fn e2e_crc(data_id: u16, payload: &[u8], crc_byte: usize) -> u8 {
    let mut digest = J1850.digest();
    digest.update(&data_id.to_le_bytes());
    for (i, b) in payload.iter().enumerate() {
        if i != crc_byte {
            digest.update(std::slice::from_ref(b));
        }
    }
    digest.finalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Check values of the AUTOSAR CRC library specification (SWS CRC Library,
    /// "8-bit SAE J1850 CRC Calculation") and the catalogue check for "123456789".
    #[test]
    fn known_j1850_vectors() {
        let vectors: [(&[u8], u8); 8] = [
            (b"123456789", 0x4B),
            (&[0x00, 0x00, 0x00, 0x00], 0x59),
            (&[0xF2, 0x01, 0x83], 0x37),
            (&[0x0F, 0xAA, 0x00, 0x55], 0x79),
            (&[0x00, 0xFF, 0x55, 0x11], 0xB8),
            (
                &[0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF],
                0xCB,
            ),
            (&[0x92, 0x6B, 0x55], 0x8C),
            (&[0xFF, 0xFF, 0xFF, 0xFF], 0x74),
        ];
        for (input, want) in vectors {
            assert_eq!(crc8_j1850(input), want, "input {input:02X?}");
        }
    }

    #[test]
    fn e2e_crc_covers_data_id_and_skips_its_own_byte() {
        let payload = [0xAA, 0x01, 0x02, 0x03];
        // Same as the plain CRC over [id_lo, id_hi, payload without byte 0].
        let want = crc8_j1850(&[0x34, 0x12, 0x01, 0x02, 0x03]);
        assert_eq!(e2e_crc(0x1234, &payload, 0), want);
        // The CRC byte's content does not matter, the data ID does.
        assert_eq!(e2e_crc(0x1234, &[0x55, 0x01, 0x02, 0x03], 0), want);
        assert_ne!(e2e_crc(0x1235, &payload, 0), want);
    }
}
