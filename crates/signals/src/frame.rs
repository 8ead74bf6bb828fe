//! A CAN or CAN FD frame in a fixed buffer: what crosses the queues between threads.

use crate::error::FrameError;

/// Largest payload of a classic CAN frame, bytes.
pub const MAX_CLASSIC_LEN: usize = 8;
/// Largest payload of a CAN FD frame, bytes.
pub const MAX_FD_LEN: usize = 64;

/// One data frame. Fixed size and `Copy`, so queues and the hot path never allocate.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub struct Frame {
    /// Identifier without flags: 11 bits, or 29 bits when `extended`.
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// CAN FD frame (payload up to 64 bytes).
    pub fd: bool,
    /// CAN FD bit rate switch.
    pub brs: bool,
    /// Payload length in bytes (0..=8 classic; an FD length up to 64).
    pub len: u8,
    /// Payload; bytes past `len` are zero.
    pub data: [u8; MAX_FD_LEN],
}

impl Default for Frame {
    fn default() -> Self {
        Self {
            id: 0,
            extended: false,
            fd: false,
            brs: false,
            len: 0,
            data: [0; MAX_FD_LEN],
        }
    }
}

impl Frame {
    /// A classic frame, or an FD frame when `fd` is set. Checks identifier and length.
    pub fn new(id: u32, extended: bool, fd: bool, payload: &[u8]) -> Result<Self, FrameError> {
        let id_max = if extended { 0x1FFF_FFFF } else { 0x7FF };
        if id > id_max {
            return Err(FrameError::IdOutOfRange { id, extended });
        }
        let len = payload.len();
        let ok = if fd {
            is_valid_fd_len(len)
        } else {
            len <= MAX_CLASSIC_LEN
        };
        if !ok {
            return Err(FrameError::BadLength { len, fd });
        }
        let mut frame = Self {
            id,
            extended,
            fd,
            len: len as u8,
            ..Self::default()
        };
        frame.data[..len].copy_from_slice(payload);
        Ok(frame)
    }

    /// The payload bytes, `len` long.
    pub fn data(&self) -> &[u8] {
        let len = usize::from(self.len).min(MAX_FD_LEN);
        &self.data[..len]
    }

    /// Mutable payload bytes, `len` long.
    pub fn data_mut(&mut self) -> &mut [u8] {
        let len = usize::from(self.len).min(MAX_FD_LEN);
        &mut self.data[..len]
    }
}

/// The payload lengths CAN FD can carry.
pub fn is_valid_fd_len(len: usize) -> bool {
    matches!(len, 0..=8 | 12 | 16 | 20 | 24 | 32 | 48 | 64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_ids_and_lengths() {
        assert!(Frame::new(0x800, false, false, &[]).is_err());
        assert!(Frame::new(0x800, true, false, &[]).is_ok());
        assert!(Frame::new(0x2000_0000, true, false, &[]).is_err());
        assert!(Frame::new(1, false, false, &[0; 9]).is_err());
        assert!(Frame::new(1, false, true, &[0; 9]).is_err());
        assert!(Frame::new(1, false, true, &[0; 12]).is_ok());
        let f = Frame::new(0x123, false, false, &[1, 2, 3]).unwrap();
        assert_eq!(f.data(), &[1, 2, 3]);
    }
}
