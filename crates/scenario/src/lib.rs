//! dct-scenario: loading `bench-configs/` files (plant, rig, TCU calibration, scenarios) with
//! errors that name the file, the key and the line; driver profiles over time.

pub mod criteria;
pub mod driver;
pub mod facts;
pub mod faults;
pub mod load;
pub mod scenario;
pub mod verdict;

pub use criteria::{judge_all, CriterionKind, CriterionSpec};
pub use driver::{DriverProfile, DriverSample};
pub use facts::{BenchFault, PhaseFacts, RunFacts, ShiftFacts};
pub use faults::ScenarioFaults;
pub use load::{load_toml, ConfigError};
pub use scenario::{PlantSpec, Scenario, TcuKind};
pub use verdict::{Judges, Outcome, ScenarioOutcome, Verdict};
