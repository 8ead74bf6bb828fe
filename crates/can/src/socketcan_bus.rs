//! SocketCAN backend: a raw CAN socket per node, CAN FD when the interface's MTU says
//! so, kernel receive timestamps, and reopening after the interface comes back.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{PoisonError, RwLock};
use std::time::{Duration, SystemTime};

use dct_signals::Frame;
use socketcan::id::FdFlags;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, CanFrame, CanSocket, EmbeddedFrame,
    ExtendedId, Frame as _, Id, Socket, SocketOptions, StandardId,
};

use crate::bus::{Bus, RxFrame, TimestampSource};
use crate::clock::unix_ns;
use crate::error::BusError;

/// MTU of a CAN FD capable interface (struct canfd_frame); classic ones have 16.
const CANFD_MTU: u32 = 72;
/// IFF_UP in /sys/class/net/*/flags.
const IFF_UP: u32 = 0x1;

enum Sock {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

/// `rx_timeout_us` when the socket is non-blocking (a zero-timeout poll).
const RX_NONBLOCKING: u64 = u64::MAX;

impl Sock {
    fn set_nonblocking(&self, on: bool) -> std::io::Result<()> {
        match self {
            Sock::Classic(s) => s.set_nonblocking(on),
            Sock::Fd(s) => s.set_nonblocking(on),
        }
    }

    fn set_read_timeout(&self, t: Duration) -> std::io::Result<()> {
        match self {
            Sock::Classic(s) => s.set_read_timeout(t),
            Sock::Fd(s) => s.set_read_timeout(t),
        }
    }
}

/// A SocketCAN interface (`can0`, `vcan0`, ...).
pub struct SocketCanBus {
    iface: String,
    sock: RwLock<Option<Sock>>,
    fd: AtomicBool,
    kernel_timestamps: AtomicBool,
    /// Receive timeout currently set on the socket, µs (avoids a syscall per read); 0 on a
    /// fresh socket, [`RX_NONBLOCKING`] when it is non-blocking.
    rx_timeout_us: AtomicU64,
    /// Error and remote frames received and ignored.
    ignored_frames: AtomicU64,
}

/// State of an interface as sysfs shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IfaceState {
    pub up: bool,
    pub mtu: u32,
}

/// Reads `/sys/class/net/<iface>/{flags,mtu}`; `None` when the interface does not exist.
pub fn iface_state(iface: &str) -> Option<IfaceState> {
    if iface.is_empty() || iface.contains('/') || iface.contains("..") {
        return None;
    }
    let read = |what: &str| std::fs::read_to_string(format!("/sys/class/net/{iface}/{what}")).ok();
    let flags = read("flags")?;
    let flags = u32::from_str_radix(flags.trim().trim_start_matches("0x"), 16).ok()?;
    let mtu = read("mtu")?.trim().parse().ok()?;
    Some(IfaceState {
        up: flags & IFF_UP != 0,
        mtu,
    })
}

impl SocketCanBus {
    /// Opens `iface`. CAN FD is used when its MTU is that of CAN FD.
    pub fn open(iface: &str) -> Result<Self, BusError> {
        let bus = Self {
            iface: iface.to_string(),
            sock: RwLock::new(None),
            fd: AtomicBool::new(false),
            kernel_timestamps: AtomicBool::new(false),
            rx_timeout_us: AtomicU64::new(0),
            ignored_frames: AtomicU64::new(0),
        };
        let sock = bus.open_socket()?;
        *bus.sock.write().unwrap_or_else(PoisonError::into_inner) = Some(sock);
        Ok(bus)
    }

    /// Whether receive timestamps come from the kernel (else from user space).
    pub fn has_kernel_timestamps(&self) -> bool {
        self.kernel_timestamps.load(Ordering::Relaxed)
    }

    /// Error and remote frames seen (and not passed on).
    pub fn ignored_frames(&self) -> u64 {
        self.ignored_frames.load(Ordering::Relaxed)
    }

    fn open_socket(&self) -> Result<Sock, BusError> {
        let state = iface_state(&self.iface).ok_or_else(|| BusError::Open {
            iface: self.iface.clone(),
            source: std::io::Error::from_raw_os_error(libc::ENODEV),
        })?;
        if !state.up {
            return Err(BusError::LinkDown {
                iface: self.iface.clone(),
                what: "interface is down".into(),
            });
        }
        let open_err = |source| BusError::Open {
            iface: self.iface.clone(),
            source,
        };
        let fd = state.mtu >= CANFD_MTU;
        let sock = if fd {
            Sock::Fd(CanFdSocket::open(&self.iface).map_err(open_err)?)
        } else {
            Sock::Classic(CanSocket::open(&self.iface).map_err(open_err)?)
        };
        let ts = match &sock {
            Sock::Classic(s) => s.set_recv_timestamp(true),
            Sock::Fd(s) => s.set_recv_timestamp(true),
        };
        if let Err(e) = &ts {
            tracing::warn!(iface = %self.iface, "no kernel receive timestamps ({e}); using user-space time");
        }
        self.kernel_timestamps.store(ts.is_ok(), Ordering::Relaxed);
        self.fd.store(fd, Ordering::Relaxed);
        self.rx_timeout_us.store(0, Ordering::Relaxed);
        Ok(sock)
    }

    fn set_timeout(&self, sock: &Sock, timeout: Duration) -> Result<(), BusError> {
        // A zero timeout is a poll: the socket goes non-blocking. SO_RCVTIMEO reads 0 as
        // "forever" and rounds a tiny timeout up to a scheduler tick (4 ms at HZ=250): every
        // empty poll would sleep that long (a virtual-time step polls once).
        let want = if timeout.is_zero() {
            RX_NONBLOCKING
        } else {
            (timeout.as_micros() as u64).clamp(1, RX_NONBLOCKING - 1)
        };
        let have = self.rx_timeout_us.load(Ordering::Relaxed);
        if have == want {
            return Ok(());
        }
        let set = || -> std::io::Result<()> {
            if want == RX_NONBLOCKING {
                return sock.set_nonblocking(true);
            }
            if have == RX_NONBLOCKING {
                sock.set_nonblocking(false)?;
            }
            sock.set_read_timeout(Duration::from_micros(want))
        };
        set().map_err(|e| BusError::from_io(&self.iface, e))?;
        self.rx_timeout_us.store(want, Ordering::Relaxed);
        Ok(())
    }

    fn lost(&self, what: &str) -> BusError {
        BusError::LinkDown {
            iface: self.iface.clone(),
            what: what.into(),
        }
    }
}

fn to_id(frame: &Frame) -> Option<Id> {
    if frame.extended {
        ExtendedId::new(frame.id).map(Id::Extended)
    } else {
        u16::try_from(frame.id)
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard)
    }
}

fn data_frame(id: u32, extended: bool, data: &[u8]) -> Option<Frame> {
    Frame::new(id, extended, false, data).ok()
}

fn from_classic(f: &CanDataFrame) -> Option<Frame> {
    data_frame(f.raw_id(), f.is_extended(), f.data())
}

fn from_fd(f: &CanFdFrame) -> Option<Frame> {
    let mut out = Frame::new(f.raw_id(), f.is_extended(), true, f.data()).ok()?;
    out.brs = f.is_brs();
    Some(out)
}

impl Bus for SocketCanBus {
    fn name(&self) -> &str {
        &self.iface
    }

    fn fd_capable(&self) -> bool {
        self.fd.load(Ordering::Relaxed)
    }

    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        let guard = self.sock.read().unwrap_or_else(PoisonError::into_inner);
        let Some(sock) = guard.as_ref() else {
            return Err(self.lost("socket closed after an earlier loss"));
        };
        let unsupported = |what: &str| BusError::Unsupported {
            iface: self.iface.clone(),
            what: what.into(),
        };
        let id = to_id(frame).ok_or_else(|| unsupported("identifier out of range"))?;
        let result = match (sock, frame.fd) {
            (Sock::Classic(s), false) => {
                let f = CanDataFrame::new(id, frame.data())
                    .ok_or_else(|| unsupported("payload too long for classic CAN"))?;
                s.write_frame(&CanFrame::Data(f))
            }
            (Sock::Fd(s), false) => {
                let f = CanDataFrame::new(id, frame.data())
                    .ok_or_else(|| unsupported("payload too long for classic CAN"))?;
                s.write_frame(&CanAnyFrame::Normal(f))
            }
            (Sock::Fd(s), true) => {
                let flags = if frame.brs {
                    FdFlags::BRS
                } else {
                    FdFlags::empty()
                };
                let f = CanFdFrame::with_flags(id, frame.data(), flags)
                    .ok_or_else(|| unsupported("payload too long for CAN FD"))?;
                s.write_frame(&CanAnyFrame::Fd(f))
            }
            (Sock::Classic(_), true) => {
                return Err(unsupported("CAN FD frame on a classic CAN interface"))
            }
        };
        result.map_err(|e| BusError::from_io(&self.iface, e))
    }

    fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError> {
        let guard = self.sock.read().unwrap_or_else(PoisonError::into_inner);
        let Some(sock) = guard.as_ref() else {
            std::thread::sleep(timeout.min(Duration::from_millis(10)));
            return Err(self.lost("socket closed after an earlier loss"));
        };
        self.set_timeout(sock, timeout)?;
        let read = match sock {
            Sock::Classic(s) => s.read_frame_with_timestamps().map(|(f, ts)| {
                let frame = match f {
                    CanFrame::Data(d) => from_classic(&d),
                    CanFrame::Remote(_) | CanFrame::Error(_) => None,
                };
                (frame, ts)
            }),
            Sock::Fd(s) => s.read_frame_with_timestamps().map(|(f, ts)| {
                let frame = match f {
                    CanAnyFrame::Normal(d) => from_classic(&d),
                    CanAnyFrame::Fd(d) => from_fd(&d),
                    CanAnyFrame::Remote(_) | CanAnyFrame::Error(_) => None,
                };
                (frame, ts)
            }),
        };
        match read {
            Ok((Some(frame), ts)) => {
                let (timestamp_ns, source) = match ts.socket {
                    Some(t) => (unix_ns(t), TimestampSource::Kernel),
                    None => (unix_ns(SystemTime::now()), TimestampSource::User),
                };
                Ok(Some(RxFrame {
                    frame,
                    timestamp_ns,
                    source,
                }))
            }
            Ok((None, _)) => {
                self.ignored_frames.fetch_add(1, Ordering::Relaxed);
                Ok(None)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(BusError::from_io(&self.iface, e)),
        }
    }

    fn reconnect(&self) -> Result<(), BusError> {
        // A socket whose interface was removed stays unbound even when an interface of
        // the same name returns: always open a fresh one.
        let sock = self.open_socket()?;
        *self.sock.write().unwrap_or_else(PoisonError::into_inner) = Some(sock);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_interfaces_fail_cleanly() {
        assert_eq!(iface_state("no-such-iface0"), None);
        assert_eq!(iface_state("../etc"), None);
        let err = SocketCanBus::open("no-such-iface0").err();
        assert!(matches!(err, Some(BusError::Open { .. })), "{err:?}");
    }

    #[test]
    fn loopback_state_reads_from_sysfs() {
        // `lo` exists on every Linux machine: up, MTU 65536.
        match iface_state("lo") {
            Some(s) => assert!(s.up && s.mtu > 0),
            None => {
                eprintln!("SKIPPED: no /sys/class/net/lo on this machine");
                assert!(
                    std::env::var_os("DCT_ALLOW_NO_SYSFS").is_some(),
                    "set DCT_ALLOW_NO_SYSFS=1 to accept"
                );
            }
        }
    }
}
