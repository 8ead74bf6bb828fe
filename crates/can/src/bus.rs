//! The one bus trait every backend implements.

use std::time::Duration;

use dct_signals::Frame;

use crate::error::BusError;

/// Where a receive timestamp was taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum TimestampSource {
    /// The kernel's socket timestamp (SO_TIMESTAMPNS).
    Kernel,
    /// Taken in user space after the read returned.
    User,
    /// The virtual bus's clock at the moment of sending.
    Virtual,
}

/// A received frame with its arrival time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RxFrame {
    pub frame: Frame,
    /// Nanoseconds since the UNIX epoch.
    pub timestamp_ns: u64,
    pub source: TimestampSource,
}

/// A CAN bus as one node sees it. Shared by an rx and a tx thread (`&self` methods),
/// never touched by the simulation thread itself.
pub trait Bus: Send + Sync {
    /// Interface name, as written into candump logs.
    fn name(&self) -> &str;
    /// Whether CAN FD frames can be sent.
    fn fd_capable(&self) -> bool;
    /// Sends one frame. Frames the node sends are not received back by it.
    fn send(&self, frame: &Frame) -> Result<(), BusError>;
    /// Waits up to `timeout` for a frame; `Ok(None)` when none came.
    fn recv(&self, timeout: Duration) -> Result<Option<RxFrame>, BusError>;
    /// Tries to get a lost interface back; `Err(LinkDown)` while it is still gone.
    fn reconnect(&self) -> Result<(), BusError>;
}

/// Waits up to `timeout` for a frame, polling without blocking for the first `spin`.
///
/// A thread that parks and is woken again costs tens of µs on a VM (a futex round trip
/// and an inter-processor interrupt). A virtual-time step hands the bus back and forth
/// twice per simulated millisecond, so its two sides poll for a short while before they
/// block. `spin` = 0 is a plain [`Bus::recv`].
pub fn recv_spinning(
    bus: &dyn Bus,
    spin: Duration,
    timeout: Duration,
) -> Result<Option<RxFrame>, BusError> {
    if !spin.is_zero() {
        let started = std::time::Instant::now();
        let spin = spin.min(timeout);
        loop {
            if let Some(rx) = bus.recv(Duration::ZERO)? {
                return Ok(Some(rx));
            }
            let spun = started.elapsed();
            if spun >= spin {
                return bus.recv(timeout.saturating_sub(spun));
            }
            std::thread::yield_now();
        }
    }
    bus.recv(timeout)
}
