//! Bus errors, with the distinction that matters: is the interface gone?

/// What a bus operation can fail with.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The interface is down or gone (ENETDOWN, ENODEV, ENXIO, ...): report, retry.
    #[error("{iface}: interface lost ({what})")]
    LinkDown { iface: String, what: String },
    /// The kernel's transmit queue is full (ENOBUFS): this frame is lost, the link is not.
    #[error("{iface}: transmit queue full")]
    TxQueueFull { iface: String },
    /// The frame cannot go on this bus (e.g. CAN FD on a classic interface).
    #[error("{iface}: {what}")]
    Unsupported { iface: String, what: String },
    #[error("{iface}: cannot open: {source}")]
    Open {
        iface: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{iface}: {source}")]
    Io {
        iface: String,
        #[source]
        source: std::io::Error,
    },
}

impl BusError {
    /// The interface is lost: the link layer keeps retrying and measures the outage.
    pub fn is_link_lost(&self) -> bool {
        matches!(self, BusError::LinkDown { .. })
    }

    /// Classifies an I/O error of a socket bound to `iface`.
    pub fn from_io(iface: &str, err: std::io::Error) -> Self {
        match err.raw_os_error() {
            Some(code) if is_link_errno(code) => BusError::LinkDown {
                iface: iface.to_string(),
                what: err.to_string(),
            },
            Some(libc::ENOBUFS) => BusError::TxQueueFull {
                iface: iface.to_string(),
            },
            _ => BusError::Io {
                iface: iface.to_string(),
                source: err,
            },
        }
    }
}

/// errno values that mean the interface went away or down.
pub fn is_link_errno(code: i32) -> bool {
    matches!(
        code,
        libc::ENETDOWN | libc::ENODEV | libc::ENXIO | libc::ENETUNREACH | libc::EBADF | libc::EIO
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_errno() {
        let e = |c| BusError::from_io("vcan0", std::io::Error::from_raw_os_error(c));
        assert!(e(libc::ENETDOWN).is_link_lost());
        assert!(e(libc::ENODEV).is_link_lost());
        assert!(e(libc::ENXIO).is_link_lost());
        assert!(matches!(e(libc::ENOBUFS), BusError::TxQueueFull { .. }));
        assert!(!e(libc::EINVAL).is_link_lost());
    }
}
