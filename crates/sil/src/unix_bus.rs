//! A two-node "bus" over Linux abstract Unix datagram sockets: a bench and a TCU process on
//! one host without CAN in the kernel (host tests of the C API, co-simulation on a laptop).
//! Iface names `unix:NAME`; each datagram is one frame. Not CAN: no arbitration, no error
//! frames, exactly two nodes. std's `UnixDatagram` rather than a crate: it has everything
//! needed (abstract addresses, timeouts).

use std::io::ErrorKind;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

use dct_can::{Bus, BusError, RxFrame, TimestampSource};
use dct_signals::Frame;

/// The iface prefix that selects this transport.
pub const PREFIX: &str = "unix:";

/// Which end of the pair a process is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Bench,
    Tcu,
}

impl Side {
    fn tag(self) -> &'static str {
        match self {
            Side::Bench => "bench",
            Side::Tcu => "tcu",
        }
    }
    fn peer(self) -> Side {
        match self {
            Side::Bench => Side::Tcu,
            Side::Tcu => Side::Bench,
        }
    }
}

/// One end of a datagram pair named `name`.
pub struct UnixDatagramBus {
    iface: String,
    socket: UnixDatagram,
    peer: SocketAddr,
}

const HEADER: usize = 6;

fn address(name: &str, side: Side) -> std::io::Result<SocketAddr> {
    SocketAddr::from_abstract_name(format!("dct-sil/{name}/{}", side.tag()))
}

impl UnixDatagramBus {
    /// Binds this side of pair `name` (the `NAME` of `unix:NAME`).
    pub fn open(name: &str, side: Side) -> Result<Self, BusError> {
        let iface = format!("{PREFIX}{name}");
        let open = |source| BusError::Open {
            iface: iface.clone(),
            source,
        };
        let socket = UnixDatagram::bind_addr(&address(name, side).map_err(open)?).map_err(open)?;
        let peer = address(name, side.peer()).map_err(open)?;
        Ok(Self {
            iface,
            socket,
            peer,
        })
    }

    fn io(&self, err: std::io::Error) -> BusError {
        BusError::from_io(&self.iface, err)
    }
}

fn encode(frame: &Frame, buf: &mut [u8; HEADER + 64]) -> usize {
    buf[..4].copy_from_slice(&frame.id.to_le_bytes());
    buf[4] = u8::from(frame.extended) | u8::from(frame.fd) << 1 | u8::from(frame.brs) << 2;
    buf[5] = frame.len;
    let data = frame.data();
    buf[HEADER..HEADER + data.len()].copy_from_slice(data);
    HEADER + data.len()
}

fn decode(buf: &[u8]) -> Option<Frame> {
    let header: [u8; HEADER] = buf.get(..HEADER)?.try_into().ok()?;
    let id = u32::from_le_bytes([header[0], header[1], header[2], header[3]]);
    let payload = buf.get(HEADER..HEADER + usize::from(header[5]))?;
    let mut frame = Frame::new(id, header[4] & 1 != 0, header[4] & 2 != 0, payload).ok()?;
    frame.brs = header[4] & 4 != 0;
    Some(frame)
}

impl Bus for UnixDatagramBus {
    fn name(&self) -> &str {
        &self.iface
    }

    fn fd_capable(&self) -> bool {
        true
    }

    /// A frame for a peer not (yet) there is dropped, as on a bus with no other node.
    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        let mut buf = [0u8; HEADER + 64];
        let n = encode(frame, &mut buf);
        match self.socket.send_to_addr(&buf[..n], &self.peer) {
            Ok(_) => Ok(()),
            Err(e) if matches!(e.kind(), ErrorKind::ConnectionRefused | ErrorKind::NotFound) => {
                Ok(())
            }
            Err(e) => Err(self.io(e)),
        }
    }

    fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError> {
        // A zero timeout is a poll: non-blocking. (SO_RCVTIMEO reads 0 as "forever" and
        // rounds a tiny one up to a scheduler tick, ~4 ms: a step would then wait for it.)
        let poll = timeout.is_zero();
        self.socket.set_nonblocking(poll).map_err(|e| self.io(e))?;
        if !poll {
            self.socket
                .set_read_timeout(Some(timeout))
                .map_err(|e| self.io(e))?;
        }
        let mut buf = [0u8; HEADER + 64];
        loop {
            match self.socket.recv(&mut buf) {
                Ok(n) => {
                    // A datagram that is not a frame is not ours: skip it.
                    if let Some(frame) = decode(&buf[..n]) {
                        return Ok(Some(RxFrame {
                            frame,
                            timestamp_ns: 0,
                            source: TimestampSource::User,
                        }));
                    }
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Ok(None)
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    fn reconnect(&self) -> Result<(), BusError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_cross_between_the_two_sides() {
        let name = format!("test-{}", std::process::id());
        let bench = UnixDatagramBus::open(&name, Side::Bench).unwrap();
        let tcu = UnixDatagramBus::open(&name, Side::Tcu).unwrap();
        let f = Frame::new(0x1234, true, true, &[9; 12]).unwrap();
        tcu.send(&f).unwrap();
        let got = bench.recv(Duration::from_secs(1)).unwrap().unwrap();
        assert_eq!(got.frame, f);
        assert_eq!(bench.recv(Duration::from_millis(1)).unwrap(), None);
        assert!(
            UnixDatagramBus::open(&name, Side::Tcu).is_err(),
            "one TCU per pair"
        );
    }

    #[test]
    fn a_missing_peer_drops_the_frame() {
        let name = format!("lonely-{}", std::process::id());
        let tcu = UnixDatagramBus::open(&name, Side::Tcu).unwrap();
        let f = Frame::new(1, false, false, &[1]).unwrap();
        assert!(tcu.send(&f).is_ok());
    }
}
