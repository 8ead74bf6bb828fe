//! dct-model: the plant. The torsional dual-clutch-transmission driveline of Brancati, Pagano,
//! Rocca (Appl. Sci. 2023, 13, 4828) as corrected in `docs/model.md`, and the paper's
//! single-pair rattle rig.
//!
//! Pure: `step(inputs, dt) -> outputs` over a state it owns. No threads, clocks, I/O or CAN,
//! and no allocation once built.

// The integrator walks parallel per-body arrays (inertia, angle, speed, torque) by index: that
// reads closer to the equations than zipped iterators.
#![allow(clippy::needless_range_loop)]
#![forbid(unsafe_code)]

pub mod clutch;
pub mod drag;
pub mod driveline;
pub mod engine;
pub mod film;
pub mod lumped;
pub mod mesh;
pub mod modal;
pub mod oil;
pub mod params;
pub mod rattle;
pub mod rig;
pub mod synchro;
pub mod vehicle;
pub mod wrap;

pub use driveline::{DriveLine, DriveLineInputs, DriveLineOutputs, SynchroCommand};
pub use params::{DriveLineParams, InitialState, ParamError, RigParams};
pub use rig::{Rig, RigOutputs};
