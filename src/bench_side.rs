//! The bench side of the bus as the sim thread sees it ([`BenchSide`]), and the one way every
//! real-time run and its replay build the bench's: [`bench_frames_with`].

use crate::frames::{BenchCommands, BenchFrames, BenchFramesSummary, BenchStatus};
use dct_can::{FaultConfig, PeerHealth, PeerTimeout, SupervisionConfig};
use dct_model::DriveLineOutputs;
use dct_scenario::{DriverSample, Scenario};
use dct_signals::{Codec, Frame};
use std::sync::Arc;

/// The bench side of the bus as the sim thread sees it: TCU frames in, actuator commands
/// out, bench frames due. All times are simulated (µs since tick 0), so that the same frames
/// at the same ticks give the same commands (replay). Implementations must not allocate,
/// lock or block in these calls: they run on the sim thread. [`BenchFrames`] is the bench's.
pub trait BenchSide: Send {
    /// A frame from the TCU, applied at simulated time `now_us`.
    fn on_rx(&mut self, now_us: u64, frame: &Frame);
    /// The commands in force at `now_us` (supervision timeouts and fallback included).
    fn commands(&mut self, now_us: u64) -> BenchCommands;
    /// The bench frames due at `now_us`, given to `emit`.
    fn transmit(
        &mut self,
        now_us: u64,
        outputs: &DriveLineOutputs,
        driver: &DriverSample,
        status: &BenchStatus,
        emit: &mut dyn FnMut(Frame),
    );
    /// The simulated time the next bench frame is due at the earliest, µs; None when
    /// unknown (the link then polls for frames instead of sleeping until then).
    fn next_frames_due_us(&self) -> Option<u64> {
        None
    }
    /// The watchdog's safe state, from now on: clutches open, forks to neutral, torque
    /// request released, whatever the TCU sends.
    fn enter_safe_state(&mut self);
    /// Receive supervision of the TCU, readable from any thread.
    fn health(&self) -> Arc<PeerHealth>;
    /// Counters for the run summary's `bus.bench` section (may allocate: called at the end);
    /// None when this bench side keeps none (the E2E and fallback verdicts then see none).
    fn bus_report(&self) -> Option<BenchFramesSummary> {
        None
    }
    /// The TCU's cyclic messages as this bench side supervises them, with their frame ids
    /// (may allocate: called before the run); empty when it supervises none.
    fn supervised(&self) -> Vec<(PeerTimeout, u32, bool)> {
        Vec::new()
    }
}

impl BenchSide for BenchFrames {
    fn on_rx(&mut self, now_us: u64, frame: &Frame) {
        BenchFrames::on_rx(self, now_us, frame);
    }
    fn commands(&mut self, now_us: u64) -> BenchCommands {
        BenchFrames::commands(self, now_us)
    }
    fn transmit(
        &mut self,
        now_us: u64,
        outputs: &DriveLineOutputs,
        driver: &DriverSample,
        status: &BenchStatus,
        emit: &mut dyn FnMut(Frame),
    ) {
        BenchFrames::transmit(self, now_us, outputs, driver, status, emit);
    }
    fn next_frames_due_us(&self) -> Option<u64> {
        BenchFrames::next_frames_due_us(self)
    }
    fn enter_safe_state(&mut self) {
        self.set_forced_safe(true);
    }
    fn health(&self) -> Arc<PeerHealth> {
        BenchFrames::health(self)
    }
    fn bus_report(&self) -> Option<BenchFramesSummary> {
        Some(self.summary())
    }
    fn supervised(&self) -> Vec<(PeerTimeout, u32, bool)> {
        BenchFrames::supervised(self)
    }
}

/// The bench side every real-time run and its replay use: the embedded DBC, no fault
/// injection, default supervision and fallback.
pub fn bench_frames_for(_scenario: &Scenario) -> Result<BenchFrames, String> {
    bench_frames_with(FaultConfig::default())
}

/// The bench side with `faults` injected on the bench's frames (the scenario's `[faults]`):
/// the embedded DBC, default supervision and fallback.
pub fn bench_frames_with(faults: FaultConfig) -> Result<BenchFrames, String> {
    let codec = Codec::embedded().map_err(|e| format!("the embedded DBC: {e}"))?;
    BenchFrames::new(Arc::new(codec), faults, SupervisionConfig::default())
        .map_err(|e| e.to_string())
}
