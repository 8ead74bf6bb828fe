//! A scripted bench: the bench's side of the step protocol by hand, for testing a TCU (the
//! client's own tests, the C API's, a supplier's) without `dct-bench`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use dct_can::{Bus, BusError};
use dct_messages::{BenchTimeSync, DecodeError, Message, StepDoneKind, TcuStepDone};
use dct_signals::Frame;

/// What went wrong on the scripted bench's side.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    #[error("bus: {0}")]
    Bus(#[from] BusError),
    #[error("no {what} within {timeout:?}; TCU frames seen: {seen}")]
    Timeout {
        what: String,
        timeout: Duration,
        seen: usize,
    },
    #[error("TCU_StepDone rejected: {0}")]
    Corrupt(DecodeError),
}

/// What the TCU answered to one step.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer {
    /// The TCU's frames before its `TCU_StepDone`, in order.
    pub frames: Vec<Frame>,
    pub done: TcuStepDone,
    /// Ready frames received meanwhile (ignored by a bench after the handshake).
    pub late_ready: usize,
}

/// The bench end of a step-protocol bus.
pub struct ScriptedBench {
    bus: Arc<dyn Bus>,
    counter: u8,
}

impl ScriptedBench {
    pub fn new(bus: Arc<dyn Bus>) -> Self {
        Self { bus, counter: 0 }
    }

    /// Sends one bench frame.
    pub fn send(&self, frame: &Frame) -> Result<(), BusError> {
        self.bus.send(frame)
    }

    /// The sealed `BENCH_TimeSync` frame of step `k` at `now_us` (advances the counter).
    pub fn time_sync_frame(&mut self, k: u16, now_us: u64, last: bool) -> Frame {
        let msg = BenchTimeSync {
            sil_final: last,
            sil_step: f64::from(k),
            sil_time_us: (now_us & u64::from(u32::MAX)) as f64,
        };
        let frame = msg.encode(self.counter);
        self.counter = (self.counter + 1) & 0x0F;
        frame
    }

    /// Closes step `k` (`last`: the final `BENCH_TimeSync`).
    pub fn time_sync(&mut self, k: u16, now_us: u64, last: bool) -> Result<(), BusError> {
        let frame = self.time_sync_frame(k, now_us, last);
        self.bus.send(&frame)
    }

    /// Waits for Ready frames; returns how many came before the first other frame or
    /// after `timeout` (at least one, or an error).
    pub fn wait_ready(&self, timeout: Duration) -> Result<usize, ScriptError> {
        let deadline = Instant::now() + timeout;
        let mut n = 0;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return if n > 0 {
                    Ok(n)
                } else {
                    Err(ScriptError::Timeout {
                        what: "Ready".into(),
                        timeout,
                        seen: n,
                    })
                };
            }
            if let Some(rx) = self.bus.recv(left)? {
                match TcuStepDone::decode(&rx.frame) {
                    Ok(d) if d.value.step_done_kind == StepDoneKind::Ready => {
                        n += 1;
                        if n == 1 {
                            return Ok(n);
                        }
                    }
                    _ => {}
                }
            }
        }
    }

    /// Collects the TCU's frames until its `TCU_StepDone` (kind StepDone).
    pub fn wait_step_done(&self, timeout: Duration) -> Result<Answer, ScriptError> {
        let deadline = Instant::now() + timeout;
        let (mut frames, mut late_ready) = (Vec::new(), 0);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ScriptError::Timeout {
                    what: "TCU_StepDone".into(),
                    timeout,
                    seen: frames.len(),
                });
            }
            let Some(rx) = self.bus.recv(left)? else {
                continue;
            };
            if rx.frame.id != TcuStepDone::ID {
                frames.push(rx.frame);
                continue;
            }
            let done = TcuStepDone::decode(&rx.frame).map_err(ScriptError::Corrupt)?;
            if done.value.step_done_kind == StepDoneKind::Ready {
                late_ready += 1;
                continue;
            }
            return Ok(Answer {
                frames,
                done: done.value,
                late_ready,
            });
        }
    }
}
