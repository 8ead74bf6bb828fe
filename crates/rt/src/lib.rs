//! dct-rt: the real-time executive (docs/design.md, "Threads and data flow").
//!
//! A sim thread runs [`TickLoop`] at a fixed rate (10 kHz by default) on absolute
//! CLOCK_MONOTONIC deadlines, sleeping until a margin before each release and spinning
//! the rest; a watchdog thread beside it applies the configured policy to deadline
//! misses, runs of misses, a stalled heartbeat and a silent TCU. Every run yields a
//! [`TimingReport`] (`timing.json`, cyclictest-style `timing.txt`).
//!
//! Entry point: [`run`] with your [`TickTask`]. Time enters only through [`Clock`], so
//! tests use [`ManualClock`] and assert no real-time figures.
//!
//! System calls go through [`sys`] (rustix; one commented `unsafe` for SCHED_FIFO, which
//! neither rustix nor nix covers): the rest of the crate has no `unsafe`.

#![deny(unsafe_code)]

pub mod attribution;
pub mod clock;
pub mod config;
pub mod doctor;
pub mod error;
pub mod executive;
pub mod hang_guard;
pub mod idle_poll;
pub mod machine;
pub mod recurring;
pub mod report;
pub mod sched;
pub mod shared;
pub mod stats;
pub mod sys;
pub mod thread_cpu;
pub mod tick_loop;
pub mod tune;
pub mod watchdog;

pub use clock::{Clock, ManualClock, MonotonicClock, WallClock};
pub use config::{Policy, RtConfig, Scheduler, WatchdogConfig};
pub use error::RtError;
pub use executive::{run, run_with_status, RunOutcome};
pub use machine::{MachineInfo, SysRoot};
pub use report::{TimingReport, TIMING_JSON, TIMING_PNG, TIMING_TXT};
pub use sched::RtGrants;
pub use shared::{Condition, LiveStatus, LoopState, RtShared};
pub use stats::{HistBin, LatencyPoint, Quantity, Summary};
pub use thread_cpu::{ThreadCpu, ThreadCpuReport};
pub use tick_loop::{StopReason, TickContext, TickLoop, TickOutcome, TickTask};
pub use watchdog::{PolicyActions, PolicyEvent, Watchdog};
