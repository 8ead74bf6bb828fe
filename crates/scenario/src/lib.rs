//! dct-scenario: loading `bench-configs/` files (plant, rig, TCU calibration, scenarios) with
//! errors that name the file, the key and the line; driver profiles over time; fault
//! windows; acceptance criteria and the verdicts judged on a run's facts.

#![forbid(unsafe_code)]

pub mod criteria;
pub mod driver;
pub mod facts;
pub mod faults;
pub mod load;
pub mod overrides;
pub mod quality;
pub mod scenario;
pub mod speed_trace;
pub mod verdict;

pub use criteria::{judge_all, CriterionKind, CriterionSpec};
pub use driver::{Driver, DriverProfile, DriverSample};
pub use facts::{BenchFault, BenchFaultSource, LaunchFacts, PhaseFacts, RunFacts, ShiftFacts};
pub use faults::ScenarioFaults;
pub use load::{load_toml, ConfigError, FileSources, Sources};
pub use quality::{QualitySettings, ShiftQuality};
pub use scenario::{PlantSpec, Scenario, TcuClock, TcuKind};
pub use speed_trace::SpeedTrace;
pub use verdict::{Judges, Outcome, ScenarioOutcome, Verdict};
