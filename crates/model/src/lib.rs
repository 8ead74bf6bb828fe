//! dct-model: the plant. The torsional dual-clutch-transmission driveline of Brancati, Pagano,
//! Rocca (Appl. Sci. 2023, 13, 4828) as corrected by `shared/physics.md`, and the paper's
//! single-pair rattle rig.
//!
//! Pure: `step(inputs, dt) -> outputs` over a state it owns. No threads, clocks, I/O or CAN,
//! and no allocation once built.

pub mod clutch;
pub mod driveline;
pub mod engine;
pub mod mesh;
pub mod params;
pub mod rattle;
pub mod rig;
pub mod synchro;

pub use driveline::{DriveLine, DriveLineInputs, DriveLineOutputs, SynchroCommand};
pub use params::{DriveLineParams, InitialState, ParamError, RigParams};
pub use rig::{Rig, RigOutputs};
