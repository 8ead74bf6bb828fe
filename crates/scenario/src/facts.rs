//! What a run measured, for the verdicts: its shifts, phases, gears, bus counts, and the
//! bench's own faults (stretches where the bench fell silent longer than the TCU tolerates).

use serde::{Deserialize, Serialize};

/// A shift as a run measured it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ShiftFacts {
    pub from: u8,
    pub to: u8,
    pub t_start_s: f64,
    /// End of the shift (simulated s); the end of the run when it is not `completed`.
    pub t_end_s: f64,
    pub duration_s: f64,
    /// False when the run ended first: it counts in the shift sequence, but its figures are
    /// partial and no shift limit judges them.
    pub completed: bool,
    pub torque_interruption: f64,
    pub clutch_slip_energy_j: f64,
    pub tie_up_nm: f64,
    /// What the passenger felt (jerk, dip, shuffle, VDV, slip time).
    #[serde(default)]
    pub quality: crate::quality::ShiftQuality,
}

/// A launch as a run measured it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LaunchFacts {
    pub t_start_s: f64,
    pub t_end_s: f64,
    /// False when the run ended during the launch: no limit judges it.
    pub completed: bool,
    pub clutch_slip_energy_j: f64,
    pub quality: crate::quality::ShiftQuality,
}

impl ShiftFacts {
    /// `"1-2"`: how scenarios name a shift.
    pub fn label(&self) -> String {
        format!("{}-{}", self.from, self.to)
    }
}

/// A phase as a run measured it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PhaseFacts {
    pub name: String,
    pub kind: String,
    /// The gear the TCU reported running in.
    pub gear: u8,
    /// Start and end (simulated s).
    pub t0_s: f64,
    pub t1_s: f64,
    pub rattle_index_w: f64,
}

/// The bench fell behind its schedule by more than a timeout of the TCU's receive
/// supervision: from `start_s` on, the TCU saw the bench go silent because of the bench, and
/// what it did next says nothing about the TCU.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BenchFault {
    /// Simulated time of the tick whose lag first crossed the shortest TCU timeout (for a
    /// [`BenchFaultSource::Link`] fault: of the tick that queued the first late frame), s.
    pub start_s: f64,
    /// How long (simulated s) the lag stayed over that timeout (for a link fault: until
    /// the last late frame reached the bus).
    pub length_s: f64,
    /// The largest lag in the episode, ms of simulated time (for a link fault: how late
    /// its latest frame reached the bus).
    pub max_lag_ms: f64,
    /// Each TCU timeout the lag crossed, e.g. `"BENCH_ClutchFb 6 ms"`.
    pub timeouts_crossed: Vec<String>,
    /// Where the bench was late.
    #[serde(default)]
    pub source: BenchFaultSource,
}

/// Where a [`BenchFault`] arose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchFaultSource {
    /// The sim thread's ticks started late (their frames with them).
    #[default]
    Tick,
    /// The ticks were on time, within what the TCU tolerates, but their frames reached the
    /// bus later than that, or never (the interface was lost): the link's doing, or a
    /// smaller lag and the link's wait together.
    Link,
    /// The ticks were on time, within what the TCU tolerates, but the TCU's frames reached
    /// the sim thread later than the bench's own supervision tolerates: the bench may have
    /// judged the TCU silent for its own delay (its rx thread's, or a smaller lag's).
    Receive,
}

/// What a run measured, for the verdicts. Lockstep runs have no deadlines and no bus
/// (`bus` false): their bus and timing criteria are skipped, never passed silently.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunFacts {
    pub shifts: Vec<ShiftFacts>,
    /// The launches (pulling away on the clutch), in time order.
    #[serde(default)]
    pub launches: Vec<LaunchFacts>,
    pub phases: Vec<PhaseFacts>,
    /// The highest gear the TCU reported running in (phases and its last status).
    pub max_gear: u8,
    pub deadline_misses: u64,
    pub e2e_errors: u64,
    pub tcu_detected_faults: u64,
    pub entered_safe_state: bool,
    /// When the safe state was entered (simulated s), where the run knows it.
    #[serde(default)]
    pub safe_state_at_s: Option<f64>,
    /// The run had a real-time loop and a bus (`dct-bench run`): deadline, E2E, TCU-fault and
    /// safe-state criteria apply.
    #[serde(default)]
    pub bus: bool,
    /// Why deadline verdicts are not binding on this run (e.g. in the TCG VM); `None`: they
    /// are.
    #[serde(default)]
    pub timing_relaxed: Option<String>,
    /// The bench's own faults, in time order; empty for lockstep and virtual-time runs.
    #[serde(default)]
    pub bench_faults: Vec<BenchFault>,
    /// The scenario has `[faults]` that this run could not inject (lockstep has no bus): its
    /// criteria are about another run, and are skipped.
    #[serde(default)]
    pub faults_not_injected: bool,
}

impl RunFacts {
    /// Until when (simulated s) the exchange with the TCU was sound: the start of the first
    /// bench fault; `None`: the whole run.
    pub fn valid_until_s(&self) -> Option<f64> {
        self.bench_faults.first().map(|f| f.start_s)
    }
}
