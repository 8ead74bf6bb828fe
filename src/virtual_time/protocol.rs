//! The frames of the virtual-time step protocol (docs/bus.md, "Virtual time"):
//! `BENCH_TimeSync` (bench -> TCU: step k computed, the TCU's time is now (k+1)·L) and
//! `TCU_StepDone` (TCU -> bench: step k done, n frames sent; or Ready before step 0).
//! Both sides encode and decode them here, so a scripted peer in a test speaks exactly
//! what the bench expects.

use dct_messages::{BenchTimeSync, DecodeError, Message, StepDoneKind, TcuStepDone};
use dct_signals::Frame;

/// The step length L, µs of simulated time: the DBC's network attribute `SilStepTimeUs`.
pub const STEP_US: u64 = dct_messages::network::SIL_STEP_TIME_US as u64;

/// `SilStep` and `StepDoneStep` wrap at 2^16.
pub fn wire_step(k: u64) -> u16 {
    (k % 65_536) as u16
}

/// `BENCH_TimeSync` for step `k` of `step_us`: SilTime = (k+1)·L (mod 2^32 µs), alive
/// counter `counter`; `last`: SilFinal, the run has ended.
pub fn time_sync(k: u64, step_us: u64, last: bool, counter: u8) -> Frame {
    BenchTimeSync {
        sil_final: last,
        sil_step: f64::from(wire_step(k)),
        sil_time_us: ((k + 1) * step_us % (1u64 << 32)) as f64,
    }
    .encode(counter & 0x0F)
}

/// A decoded `BENCH_TimeSync`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeSync {
    pub step: u16,
    pub time_us: u32,
    pub last: bool,
    pub counter: u8,
}

/// Decodes a `BENCH_TimeSync` (identifier, length and CRC checked).
pub fn decode_time_sync(frame: &Frame) -> Result<TimeSync, DecodeError> {
    let d = BenchTimeSync::decode(frame)?;
    Ok(TimeSync {
        step: d.value.sil_step as u16,
        time_us: d.value.sil_time_us as u32,
        last: d.value.sil_final,
        counter: d.counter.unwrap_or(0),
    })
}

/// What a `TCU_StepDone` says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// The TCU is there (before step 0; re-sent until the first TimeSync).
    Ready,
    /// Step `step` done, `frames` frames sent for it.
    Done { step: u16, frames: u16 },
}

/// A decoded `TCU_StepDone` and its alive counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepDone {
    pub answer: Answer,
    pub counter: u8,
}

/// The `TCU_StepDone` frame of `answer` with alive counter `counter`.
pub fn step_done(answer: Answer, counter: u8) -> Frame {
    let (kind, step, frames) = match answer {
        Answer::Ready => (StepDoneKind::Ready, 0, 0),
        Answer::Done { step, frames } => (StepDoneKind::StepDone, step, frames),
    };
    TcuStepDone {
        step_done_kind: kind,
        step_done_step: f64::from(step),
        step_done_frames: f64::from(frames),
    }
    .encode(counter & 0x0F)
}

/// Decodes a `TCU_StepDone` (identifier, length and CRC checked; an unknown kind is an
/// error too: the frame cannot be applied).
pub fn decode_step_done(frame: &Frame) -> Result<StepDone, String> {
    let d = TcuStepDone::decode(frame).map_err(|e| e.to_string())?;
    if d.invalid {
        return Err("StepDoneKind holds a value the DBC does not name".into());
    }
    let answer = match d.value.step_done_kind {
        StepDoneKind::Ready => Answer::Ready,
        StepDoneKind::StepDone => Answer::Done {
            step: d.value.step_done_step as u16,
            frames: d.value.step_done_frames as u16,
        },
    };
    Ok(StepDone {
        answer,
        counter: d.counter.unwrap_or(0),
    })
}

pub fn is_time_sync(frame: &Frame) -> bool {
    frame.id == BenchTimeSync::ID && !frame.extended
}

pub fn is_step_done(frame: &Frame) -> bool {
    frame.id == TcuStepDone::ID && !frame.extended
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_and_wrap() {
        let f = time_sync(65_537, STEP_US, false, 17);
        let t = decode_time_sync(&f).unwrap();
        assert_eq!(
            (t.step, t.time_us, t.last, t.counter),
            (1, 65_538_000, false, 1)
        );
        let done = Answer::Done {
            step: 7,
            frames: 12,
        };
        let d = decode_step_done(&step_done(done, 3)).unwrap();
        assert_eq!((d.answer, d.counter), (done, 3));
        let r = decode_step_done(&step_done(Answer::Ready, 0)).unwrap();
        assert_eq!(r.answer, Answer::Ready);
        let mut bad = step_done(done, 3);
        bad.data_mut()[0] ^= 0xFF;
        assert!(decode_step_done(&bad).unwrap_err().contains("CRC"));
    }
}
