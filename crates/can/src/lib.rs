//! dct-can: the buses between the bench and the TCU.
//!
//! - [`Bus`]: one trait; backends [`SocketCanBus`] (classic CAN, CAN FD when the interface
//!   has it, kernel receive timestamps) and [`VirtualBus`] (in process, several nodes).
//! - [`link::start`]: rx, tx and candump-log threads; the simulation thread talks to them
//!   through a [`SimPort`] of bounded queues and never blocks.
//! - [`Transmitter`]: the transmit schedule from the DBC cycle times, alive counters, CRC
//!   and [fault injection](fault) on the node's own frames.
//! - [`RxSupervisor`]: timeouts and E2E checks of the peer's frames, and the
//!   [`PeerHealth`] flags the watchdog reads.

#![deny(unsafe_code)]

pub mod bus;
pub mod candump;
pub mod clock;
pub mod error;
pub mod fault;
pub mod flood;
pub mod link;
pub mod period;
pub mod schedule;
pub mod socketcan_bus;
pub mod supervision;
pub mod transmitter;
pub mod virtual_bus;

pub use bus::{Bus, PollThenBlock, RxFrame, TimestampSource};
pub use clock::{Clock, ManualClock, SystemClock, WallClock};
pub use dct_signals::Frame;
pub use error::BusError;
pub use fault::{FaultConfig, FaultConfigError, FaultKind, FaultSpec};
pub use flood::{spawn_flood_on, FloodConfig, FloodHandle};
pub use link::{
    Due, FrameLatency, LateSend, LatencyRecorder, LinkConfig, LinkHandle, LinkReport, SimPort,
    TxWait, MAX_LATE_SENDS,
};
pub use period::{PeriodReport, PeriodStats};
pub use schedule::TxSchedule;
pub use socketcan_bus::SocketCanBus;
pub use supervision::{
    least_tolerant, peer_timeouts, shortest_timeout_us, PeerHealth, PeerTimeout, RxSupervisor,
    SupervisionConfig, SupervisionSummary,
};
pub use transmitter::{Transmitter, TxCounts};
pub use virtual_bus::{VirtualBus, VirtualNode};
