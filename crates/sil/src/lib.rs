//! dct-sil: the TCU side of virtual time (the step protocol of docs/bus.md, "Virtual
//! time"; how to use it: docs/sil-client.md).
//!
//! The bench computes step k of simulated time, sends its frames and `BENCH_TimeSync(k)`;
//! the TCU, through a [`SilClient`], gets those frames with the step's time, computes, sends
//! its frames and `TCU_StepDone(k, n)`. A TCU run this way sees the same time as the plant,
//! however slow either side is.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use dct_sil::{open_iface, SilClient, SilConfig, StepEvent};
//! let mut sil = SilClient::new(open_iface("vcan0")?, SilConfig::default())?;
//! loop {
//!     match sil.wait_step()? {
//!         StepEvent::Step(step) => {
//!             for frame in &step.frames { /* apply at step.now_us */ }
//!             // sil.send(&my_frame)?;
//!             sil.step_done()?;
//!         }
//!         StepEvent::Final { .. } => break,
//!     }
//! }
//! # Ok(()) }
//! ```

#![deny(unsafe_code)]

mod client;
mod error;
pub mod scripted;
pub mod unix_bus;

use std::sync::Arc;

pub use client::{SilClient, SilConfig, SilCounts, Step, StepEvent};
pub use error::{CandumpFrame, Seen, SilError, FRAMES_QUOTED};

use dct_can::{Bus, BusError, SocketCanBus};

/// Opens the TCU's end of `iface`: a SocketCAN interface (`vcan0`, `can0`), or
/// `unix:NAME` for the host-only [`unix_bus`] pair.
pub fn open_iface(iface: &str) -> Result<Arc<dyn Bus>, BusError> {
    open_end(iface, unix_bus::Side::Tcu)
}

/// Opens `side`'s end of `iface` (the bench opens [`unix_bus::Side::Bench`]).
pub fn open_end(iface: &str, side: unix_bus::Side) -> Result<Arc<dyn Bus>, BusError> {
    Ok(match iface.strip_prefix(unix_bus::PREFIX) {
        Some(name) => Arc::new(unix_bus::UnixDatagramBus::open(name, side)?),
        None => Arc::new(SocketCanBus::open(iface)?),
    })
}

#[cfg(test)]
mod tests;
