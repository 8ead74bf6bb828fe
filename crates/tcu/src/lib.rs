//! dct-tcu: the reference transmission control unit, at the level of signals: sensor values in,
//! actuator commands out (clutch clamp-force targets, synchroniser target gear and fork force per
//! shaft, engine torque reduction). It knows nothing of CAN frames and nothing of the plant's
//! internals; the CAN-speaking `dct-tcu` binary wraps this same code.
//!
//! Strategies from the paper: (a) pre-select the next gear just before each upshift; (b)
//! pre-select it as soon as the previous shift's clutch engagement has ended.

#![forbid(unsafe_code)]

pub mod can_tcu;
pub mod config;
pub mod controller;

pub use config::{ShiftStrategy, TcuConfig, TcuConfigError};
pub use controller::{
    DriverLever, ShiftPhase, SyncCommand, SyncFeedback, Tcu, TcuInputs, TcuOutputs,
};
