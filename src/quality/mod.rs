//! Measurement of what a run did to the driveline and the passenger: zero-phase band RMS of
//! the shaft speeds (oscillation without the speed ramps), and shift quality from the vehicle
//! acceleration. Settings come from the scenario's `[quality]` (docs/scenarios.md).

pub mod band_rms;
pub mod filter;
pub mod vehicle;

pub use band_rms::BandRms;
pub use vehicle::{QualityWatch, VehicleFilters, VehicleTick};
