//! The step report of a virtual-time run (`step.json`, summary.json's `step`, the console
//! line): it replaces the timing reports, which say nothing in virtual time.

use super::errors::StepError;
use serde::Serialize;
use std::time::Duration;

/// Counts and wall-time shares of a virtual-time run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StepReport {
    /// Step length L, µs of simulated time.
    pub step_us: u64,
    /// Steps answered by the TCU.
    pub steps: u64,
    pub ticks: u64,
    pub simulated_s: f64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    /// Simulated seconds per wall second.
    pub realtime_factor: f64,
    /// Wall time stepping the plant and the bench side, s.
    pub plant_s: f64,
    /// Wall time sending and receiving frames (waits for the TCU excluded), s.
    pub bus_s: f64,
    /// Wall time from each TimeSync to its StepDone, s.
    pub tcu_wait_s: f64,
    pub bench_frames: u64,
    pub tcu_frames: u64,
    /// StepDone frames for the step before (duplicates), ignored.
    pub duplicates_ignored: u64,
    /// Ready frames after the handshake, ignored.
    pub ready_ignored: u64,
    /// StepDone alive counters that did not follow the previous one.
    pub counter_errors: u64,
    /// Frames for the journal the writer never took (the writer thread is gone).
    pub records_lost: u64,
    /// Why the run stopped before its end.
    pub error: Option<StepError>,
}

/// Wall time spent, accumulated per share.
#[derive(Debug, Clone, Copy, Default)]
pub struct WallShares {
    pub plant: Duration,
    pub bus: Duration,
    pub tcu_wait: Duration,
}

impl StepReport {
    /// Fills the rates and shares from the run's totals.
    pub fn finish(&mut self, wall: Duration, shares: WallShares, tick_s: f64) {
        self.wall_s = wall.as_secs_f64();
        self.simulated_s = self.ticks as f64 * tick_s;
        let w = self.wall_s.max(1e-9);
        self.steps_per_s = self.steps as f64 / w;
        self.realtime_factor = self.simulated_s / w;
        self.plant_s = shares.plant.as_secs_f64();
        self.bus_s = shares.bus.as_secs_f64();
        self.tcu_wait_s = shares.tcu_wait.as_secs_f64();
    }

    /// The console line.
    pub fn line(&self) -> String {
        let pct = |x: f64| 100.0 * x / self.wall_s.max(1e-9);
        format!(
            "  virtual time: {} steps of {} us, {:.3} s simulated in {:.3} s wall ({:.1}x real time, {:.0} steps/s); \
             wall: plant {:.0} %, bus {:.0} %, waiting for the TCU {:.0} %; duplicates {}, late Ready {}, counter errors {}",
            self.steps,
            self.step_us,
            self.simulated_s,
            self.wall_s,
            self.realtime_factor,
            self.steps_per_s,
            pct(self.plant_s),
            pct(self.bus_s),
            pct(self.tcu_wait_s),
            self.duplicates_ignored,
            self.ready_ignored,
            self.counter_errors
        )
    }
}
