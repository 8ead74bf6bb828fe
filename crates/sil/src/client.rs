//! [`SilClient`]: the TCU's side of the step protocol (docs/sil-client.md).
//!
//! Frames received are buffered until `BENCH_TimeSync(k)`; [`SilClient::wait_step`] then
//! hands them over with the step's simulated time, the TCU sends its frames through
//! [`SilClient::send`] (counted) and closes the step with [`SilClient::step_done`]. The wall
//! clock is used only to re-send Ready during the handshake and to notice a bench that
//! has gone: nothing the TCU computes may depend on it.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use dct_can::{Bus, BusError, PollThenBlock};
use dct_messages::{BenchTimeSync, Message, StepDoneKind, TcuStepDone};
use dct_signals::Frame;

use crate::error::{Seen, SilError, FRAMES_QUOTED};

/// Wall-clock settings of the client (simulated time comes from the bench).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SilConfig {
    /// Ready is re-sent this often until the first `BENCH_TimeSync`, wall ms.
    pub ready_resend_wall_ms: u64,
    /// No `BENCH_TimeSync` for this long after a step: the bench is gone, wall s.
    pub bench_timeout_wall_s: f64,
    /// The same before the first step (the bench may start after the TCU), wall s.
    pub startup_timeout_wall_s: f64,
    /// Poll the bus this long before blocking on it, wall us (0..=100000; 0 = block at
    /// once): a parked thread on a VM is woken tens of us late, every step.
    pub poll_before_block_wall_us: u32,
}

impl Default for SilConfig {
    fn default() -> Self {
        Self {
            ready_resend_wall_ms: 100,
            bench_timeout_wall_s: 10.0,
            startup_timeout_wall_s: 60.0,
            poll_before_block_wall_us: 1000,
        }
    }
}

impl SilConfig {
    /// Every field in range, or what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.ready_resend_wall_ms == 0 {
            return Err("ready_resend_wall_ms must be at least 1".into());
        }
        for (name, v) in [
            ("bench_timeout_wall_s", self.bench_timeout_wall_s),
            ("startup_timeout_wall_s", self.startup_timeout_wall_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1e6) {
                return Err(format!(
                    "{name} must be a positive number of seconds, got {v}"
                ));
            }
        }
        if self.poll_before_block_wall_us > 100_000 {
            return Err(format!(
                "poll_before_block_wall_us must be within 0..=100000, got {}",
                self.poll_before_block_wall_us
            ));
        }
        Ok(())
    }
}

/// One step of simulated time, as `BENCH_TimeSync(k)` closed it.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The step counter `SilStep` (wraps at 65536).
    pub k: u16,
    /// Steps started before this one (does not wrap).
    pub index: u64,
    /// Simulated time of the step (its end, `SilTime`), µs, unwrapped past 2^32.
    pub now_us: u64,
    /// Every frame received since the previous `BENCH_TimeSync`, in arrival order.
    pub frames: Vec<Frame>,
}

/// What [`SilClient::wait_step`] returns.
#[derive(Clone, Debug, PartialEq)]
pub enum StepEvent {
    /// A step to compute and answer with [`SilClient::step_done`].
    Step(Step),
    /// The bench has ended the run (`SilFinal = 1`): answer nothing, exit 0.
    Final {
        k: u16,
        now_us: u64,
        /// Frames received after the last step, never processed.
        unprocessed_frames: usize,
    },
}

/// What the client counted (for the TCU's report).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SilCounts {
    /// Steps started.
    pub steps: u64,
    /// Frames received (every identifier, `BENCH_TimeSync` included).
    pub frames_received: u64,
    /// Frames sent through [`SilClient::send`].
    pub frames_sent: u64,
    /// Ready frames sent during the handshake.
    pub ready_sent: u64,
    /// `TCU_StepDone(k)` frames sent.
    pub step_done_sent: u64,
    /// `BENCH_TimeSync` whose alive counter did not follow the previous one.
    pub timesync_counter_errors: u64,
}

/// The TCU's client of the step protocol on one bus.
pub struct SilClient {
    bus: Arc<dyn Bus>,
    config: SilConfig,
    poller: PollThenBlock,
    /// The step the next `BENCH_TimeSync` must carry.
    next_k: u16,
    /// The step in progress (between `wait_step` and `step_done`).
    current: Option<u16>,
    synced: bool,
    finished: bool,
    pending: Vec<Frame>,
    last_frames: VecDeque<Frame>,
    last_step: Option<u16>,
    last_time_raw: Option<u32>,
    time_epoch: u64,
    now_us: Option<u64>,
    timesync_counter: Option<u8>,
    step_done_counter: u8,
    sent_in_step: u64,
    counts: SilCounts,
}

impl SilClient {
    /// A client on `bus`; nothing is sent until the first [`SilClient::wait_step`].
    pub fn new(bus: Arc<dyn Bus>, config: SilConfig) -> Result<Self, SilError> {
        config.validate().map_err(SilError::Config)?;
        let poll = Duration::from_micros(u64::from(config.poll_before_block_wall_us));
        Ok(Self {
            bus,
            config,
            poller: PollThenBlock::new(poll),
            next_k: 0,
            current: None,
            synced: false,
            finished: false,
            pending: Vec::new(),
            last_frames: VecDeque::with_capacity(FRAMES_QUOTED),
            last_step: None,
            last_time_raw: None,
            time_epoch: 0,
            now_us: None,
            timesync_counter: None,
            step_done_counter: 0,
            sent_in_step: 0,
            counts: SilCounts::default(),
        })
    }

    pub fn counts(&self) -> SilCounts {
        self.counts
    }

    /// What the client has seen so far (step, simulated time, last frames).
    pub fn seen(&self) -> Seen {
        Seen::new(self.last_step, self.now_us, &self.last_frames)
    }

    /// Simulated time of the current (or last) step, µs.
    pub fn now_us(&self) -> Option<u64> {
        self.now_us
    }

    /// Waits for the next `BENCH_TimeSync`, re-sending Ready until the first one.
    pub fn wait_step(&mut self) -> Result<StepEvent, SilError> {
        if let Some(k) = self.current {
            return Err(self.usage(format!("wait_step before step_done of step {k}")));
        }
        if self.finished {
            return Err(self.usage("wait_step after the final BENCH_TimeSync".into()));
        }
        let started = Instant::now();
        let timeout = Duration::from_secs_f64(if self.synced {
            self.config.bench_timeout_wall_s
        } else {
            self.config.startup_timeout_wall_s
        });
        let resend = Duration::from_millis(self.config.ready_resend_wall_ms);
        let mut next_ready = started;
        loop {
            let now = Instant::now();
            if !self.synced && now >= next_ready {
                self.send_ready()?;
                next_ready = now + resend;
            }
            let waited = now.duration_since(started);
            if waited >= timeout {
                return Err(SilError::BenchSilent {
                    waited_s: waited.as_secs_f64(),
                    seen: self.seen(),
                });
            }
            let mut slice = timeout - waited;
            if !self.synced {
                slice = slice.min(next_ready.saturating_duration_since(now));
            }
            // Polling pays only between steps; the handshake waits for a bench that may not
            // have started yet.
            let got = if self.synced {
                self.poller.recv(self.bus.as_ref(), slice)
            } else {
                self.bus.recv(slice)
            };
            match got {
                Ok(None) => {}
                Ok(Some(rx)) => {
                    if let Some(event) = self.on_frame(rx.frame)? {
                        return Ok(event);
                    }
                }
                Err(e) => return Err(self.bus_error(e)),
            }
        }
    }

    /// Sends one of the TCU's frames for the current step.
    pub fn send(&mut self, frame: &Frame) -> Result<(), SilError> {
        if self.current.is_none() {
            return Err(self.usage(format!(
                "send of {} outside a step (before the first BENCH_TimeSync or after step_done)",
                crate::error::CandumpFrame(frame)
            )));
        }
        if frame.fd && !self.bus.fd_capable() {
            return Err(SilError::BadFrame {
                frame: Box::new(*frame),
                what: format!("{} is not CAN FD capable", self.bus.name()),
            });
        }
        self.bus.send(frame).map_err(|e| self.bus_error(e))?;
        self.sent_in_step += 1;
        self.counts.frames_sent += 1;
        Ok(())
    }

    /// Closes the current step: `TCU_StepDone(k, frames sent)`.
    pub fn step_done(&mut self) -> Result<(), SilError> {
        let Some(k) = self.current else {
            return Err(self.usage("step_done outside a step".into()));
        };
        if self.sent_in_step > u64::from(u16::MAX) {
            return Err(self.usage(format!(
                "{} frames sent in step {k}: StepDoneFrames holds at most 65535",
                self.sent_in_step
            )));
        }
        let done = TcuStepDone {
            step_done_kind: StepDoneKind::StepDone,
            step_done_step: f64::from(k),
            step_done_frames: self.sent_in_step as f64,
        };
        self.send_step_done(&done)?;
        self.counts.step_done_sent += 1;
        self.current = None;
        Ok(())
    }

    fn send_ready(&mut self) -> Result<(), SilError> {
        let ready = TcuStepDone {
            step_done_kind: StepDoneKind::Ready,
            ..TcuStepDone::default()
        };
        // Every Ready is the same frame repeated, alive counter 0: how many were sent
        // depends on wall time, and must not shift the StepDone sequence (which starts at 0
        // with StepDone(0)), or two runs' logs would differ.
        let frame = ready.encode(0);
        self.bus.send(&frame).map_err(|e| self.bus_error(e))?;
        self.counts.ready_sent += 1;
        Ok(())
    }

    fn send_step_done(&mut self, msg: &TcuStepDone) -> Result<(), SilError> {
        let frame = msg.encode(self.step_done_counter);
        self.bus.send(&frame).map_err(|e| self.bus_error(e))?;
        self.step_done_counter = (self.step_done_counter + 1) & 0x0F;
        Ok(())
    }

    fn on_frame(&mut self, frame: Frame) -> Result<Option<StepEvent>, SilError> {
        self.counts.frames_received += 1;
        if self.last_frames.len() == FRAMES_QUOTED {
            self.last_frames.pop_front();
        }
        self.last_frames.push_back(frame);
        if frame.id != BenchTimeSync::ID || frame.extended {
            self.pending.push(frame);
            return Ok(None);
        }
        self.on_time_sync(frame).map(Some)
    }

    fn on_time_sync(&mut self, frame: Frame) -> Result<StepEvent, SilError> {
        let decoded =
            BenchTimeSync::decode(&frame).map_err(|source| SilError::TimeSyncCorrupt {
                source,
                frame: Box::new(frame),
                seen: self.seen(),
            })?;
        if let (Some(prev), Some(c)) = (self.timesync_counter, decoded.counter) {
            if c != (prev + 1) & 0x0F {
                self.counts.timesync_counter_errors += 1;
            }
        }
        self.timesync_counter = decoded.counter;
        let sync = decoded.value;
        let k = sync.sil_step as u16;
        if k != self.next_k {
            return Err(SilError::OutOfSequence {
                expected: self.next_k,
                got: k,
                seen: self.seen(),
            });
        }
        // The final TimeSync may repeat the last step's end time: only steps must advance.
        let now_us = match (sync.sil_final, self.now_us) {
            (true, Some(last)) => self.unwrap_time(k, sync.sil_time_us as u32).unwrap_or(last),
            _ => self.unwrap_time(k, sync.sil_time_us as u32)?,
        };
        self.synced = true;
        self.next_k = k.wrapping_add(1);
        self.last_step = Some(k);
        self.now_us = Some(now_us);
        if sync.sil_final {
            self.finished = true;
            return Ok(StepEvent::Final {
                k,
                now_us,
                unprocessed_frames: std::mem::take(&mut self.pending).len(),
            });
        }
        self.current = Some(k);
        self.sent_in_step = 0;
        let index = self.counts.steps;
        self.counts.steps += 1;
        Ok(StepEvent::Step(Step {
            k,
            index,
            now_us,
            frames: std::mem::take(&mut self.pending),
        }))
    }

    /// `SilTime` wraps at 2^32 µs (71.6 min): a drop by more than half the range is a wrap,
    /// any other drop (or no advance) a broken bench.
    fn unwrap_time(&mut self, k: u16, raw: u32) -> Result<u64, SilError> {
        if let Some(last) = self.last_time_raw {
            if raw < last && last - raw > u32::MAX / 2 {
                self.time_epoch += 1;
            } else if raw <= last {
                return Err(SilError::TimeNotAdvancing {
                    k,
                    was_us: self.now_us.unwrap_or(0),
                    got_us: (self.time_epoch << 32) | u64::from(raw),
                    seen: self.seen(),
                });
            }
        }
        self.last_time_raw = Some(raw);
        Ok((self.time_epoch << 32) | u64::from(raw))
    }

    fn usage(&self, what: String) -> SilError {
        SilError::Usage {
            what,
            seen: self.seen(),
        }
    }

    fn bus_error(&self, source: BusError) -> SilError {
        let seen = self.seen();
        if source.is_link_lost() {
            SilError::LinkLost { source, seen }
        } else {
            SilError::Bus { source, seen }
        }
    }
}
