//! An in-process CAN bus: several nodes, timestamps from a [`Clock`], broadcast to every
//! node but the sender (as SocketCAN does by default). For tests, lockstep runs and the
//! embedded default; it can also go "down" to exercise the lost-interface handling, and
//! flood itself with unknown identifiers.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TryRecvError, TrySendError};
use dct_signals::Frame;

use crate::bus::{Bus, RxFrame, TimestampSource};
use crate::clock::{Clock, SystemClock};
use crate::error::BusError;
pub use crate::flood::{FloodConfig, FloodHandle};

/// Receive buffer of one virtual node, frames (the kernel's default is of this order).
pub const DEFAULT_NODE_BUFFER: usize = 4096;

struct Hub {
    name: String,
    fd: bool,
    clock: Arc<dyn Clock>,
    link_up: AtomicBool,
    nodes: Mutex<Vec<(usize, Sender<RxFrame>)>>,
    next_node: AtomicU64,
    /// Frames a node could not take because its buffer was full.
    overruns: AtomicU64,
}

/// The bus itself: make nodes from it.
#[derive(Clone)]
pub struct VirtualBus {
    hub: Arc<Hub>,
}

impl VirtualBus {
    /// A CAN FD capable bus named `name` on the system clock.
    pub fn new(name: &str) -> Self {
        Self::with_clock(name, Arc::new(SystemClock::new()))
    }

    /// A bus whose timestamps come from `clock`.
    pub fn with_clock(name: &str, clock: Arc<dyn Clock>) -> Self {
        Self {
            hub: Arc::new(Hub {
                name: name.to_string(),
                fd: true,
                clock,
                link_up: AtomicBool::new(true),
                nodes: Mutex::new(Vec::new()),
                next_node: AtomicU64::new(0),
                overruns: AtomicU64::new(0),
            }),
        }
    }

    /// A new node with a receive buffer of `buffer` frames.
    pub fn node(&self, buffer: usize) -> VirtualNode {
        let id = self.hub.next_node.fetch_add(1, Ordering::Relaxed) as usize;
        let (tx, rx) = crossbeam_channel::bounded(buffer.max(1));
        if let Ok(mut nodes) = self.hub.nodes.lock() {
            nodes.push((id, tx));
        }
        VirtualNode {
            hub: self.hub.clone(),
            id,
            rx,
        }
    }

    /// Takes the whole bus down (every send and receive fails with `LinkDown`) or back up.
    pub fn set_link_up(&self, up: bool) {
        self.hub.link_up.store(up, Ordering::Release);
    }

    /// Frames lost because a node's receive buffer was full.
    pub fn overruns(&self) -> u64 {
        self.hub.overruns.load(Ordering::Relaxed)
    }

    /// Starts a thread that sends frames with identifiers the DBC does not know, at
    /// `rate_hz`, until stopped or `duration` has passed. This is the load of the
    /// "10,000 frames/s of unknown IDs" check.
    pub fn spawn_flood(&self, config: FloodConfig) -> std::io::Result<FloodHandle> {
        let node = self.node(1);
        // The flooder never reads: leave the bus so that nobody fills its buffer.
        node.detach();
        crate::flood::spawn_flood_on(Arc::new(node), config)
    }
}

/// One node on a [`VirtualBus`].
pub struct VirtualNode {
    hub: Arc<Hub>,
    id: usize,
    rx: Receiver<RxFrame>,
}

impl VirtualNode {
    fn detach(&self) {
        if let Ok(mut nodes) = self.hub.nodes.lock() {
            nodes.retain(|(id, _)| *id != self.id);
        }
    }

    fn down(&self) -> BusError {
        BusError::LinkDown {
            iface: self.hub.name.clone(),
            what: "virtual bus set down".into(),
        }
    }
}

impl Drop for VirtualNode {
    fn drop(&mut self) {
        self.detach();
    }
}

impl Bus for VirtualNode {
    fn name(&self) -> &str {
        &self.hub.name
    }

    fn fd_capable(&self) -> bool {
        self.hub.fd
    }

    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        if !self.hub.link_up.load(Ordering::Acquire) {
            return Err(self.down());
        }
        let rx = RxFrame {
            frame: *frame,
            timestamp_ns: self.hub.clock.now_ns(),
            source: TimestampSource::Virtual,
        };
        let nodes = self.hub.nodes.lock().map_err(|_| BusError::Io {
            iface: self.hub.name.clone(),
            source: std::io::Error::other("virtual bus lock poisoned"),
        })?;
        for (id, tx) in nodes.iter() {
            if *id == self.id {
                continue;
            }
            if let Err(TrySendError::Full(_)) = tx.try_send(rx) {
                self.hub.overruns.fetch_add(1, Ordering::Relaxed);
            }
        }
        Ok(())
    }

    fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError> {
        if !self.hub.link_up.load(Ordering::Acquire) {
            // A down link has nothing to read: wait as a socket would, then say so.
            std::thread::sleep(timeout.min(Duration::from_millis(10)));
            return Err(self.down());
        }
        if timeout.is_zero() {
            // A poll: no deadline to compute, no backoff.
            return match self.rx.try_recv() {
                Ok(f) => Ok(Some(f)),
                Err(TryRecvError::Empty) => Ok(None),
                Err(TryRecvError::Disconnected) => Err(self.down()),
            };
        }
        match self.rx.recv_timeout(timeout) {
            Ok(f) => Ok(Some(f)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(self.down()),
        }
    }

    fn reconnect(&self) -> Result<(), BusError> {
        if self.hub.link_up.load(Ordering::Acquire) {
            Ok(())
        } else {
            Err(self.down())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;

    #[test]
    fn broadcasts_to_others_with_timestamps() {
        let clock = Arc::new(ManualClock::new(5_000));
        let bus = VirtualBus::with_clock("vbus", clock.clone());
        let (a, b, c) = (bus.node(8), bus.node(8), bus.node(8));
        let f = Frame::new(0x123, false, false, &[1, 2]).unwrap();
        a.send(&f).unwrap();
        let timeout = Duration::from_millis(1);
        assert_eq!(a.recv(timeout).unwrap(), None, "no echo to the sender");
        for n in [&b, &c] {
            let got = n.recv(timeout).unwrap().unwrap();
            assert_eq!(got.frame, f);
            assert_eq!(got.timestamp_ns, 5_000);
        }
    }

    #[test]
    fn full_buffers_count_overruns_and_down_links_fail() {
        let bus = VirtualBus::new("vbus");
        let (a, _b) = (bus.node(1), bus.node(1));
        let f = Frame::new(1, false, false, &[]).unwrap();
        a.send(&f).unwrap();
        a.send(&f).unwrap();
        assert_eq!(bus.overruns(), 1);
        bus.set_link_up(false);
        assert!(a.send(&f).unwrap_err().is_link_lost());
        assert!(a.reconnect().is_err());
        bus.set_link_up(true);
        assert!(a.reconnect().is_ok());
    }
}
