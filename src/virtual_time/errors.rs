//! How a virtual-time run can fail on the protocol (docs/bus.md, "Virtual time", Errors).

use serde::Serialize;

/// A step-protocol failure: the run stops at the step named, every report is written.
#[derive(Debug, Clone, PartialEq, Serialize, thiserror::Error)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StepError {
    #[error(
        "the TCU did not answer: no TCU_StepDone for step {step} (simulated time {sim_time_s:.6} s) \
         within {waited_s:.1} s of wall time; last frames seen: {}",
        last_frames_text(last_frames)
    )]
    NoAnswer {
        step: u64,
        sim_time_s: f64,
        waited_s: f64,
        last_frames: Vec<String>,
    },
    #[error(
        "the TCU did not say Ready within {waited_s:.1} s of wall time; last frames seen: {}",
        last_frames_text(last_frames)
    )]
    NotReady {
        waited_s: f64,
        last_frames: Vec<String>,
    },
    #[error("TCU_StepDone for step {got} while step {expected} was expected (simulated time {sim_time_s:.6} s)")]
    WrongStep {
        expected: u16,
        got: u16,
        sim_time_s: f64,
    },
    #[error("a corrupt TCU_StepDone at step {step}: {why} (frame {frame})")]
    BadStepDone {
        step: u64,
        why: String,
        frame: String,
    },
    #[error(
        "frame {frame} from the TCU after its TCU_StepDone({step}), before the next BENCH_TimeSync"
    )]
    FrameAfterStepDone { step: u64, frame: String },
    #[error("TCU_StepDone({step}) says {expected} frames were sent for the step, the bench received {seen}")]
    FrameCount {
        step: u64,
        expected: u16,
        seen: usize,
    },
    #[error("the bus failed at step {step}: {why}")]
    Bus { step: u64, why: String },
}

fn last_frames_text(frames: &[String]) -> String {
    if frames.is_empty() {
        "none".into()
    } else {
        frames.join(", ")
    }
}
