//! The bench as time master: step k computes its ticks (TCU frames of step k-1 applied from
//! its first tick), sends the bench frames due, then `BENCH_TimeSync(k)`, and waits for the
//! TCU's frames and `TCU_StepDone(k)`. Supervision, schedules and fault windows see
//! simulated time only; the wall clock only bounds the wait for the TCU and is measured for
//! the step report.

use super::errors::StepError;
use super::protocol::{self, Answer};
use super::report::{StepReport, WallShares};
use crate::bench_side::BenchSide;
use crate::frames::{BenchState, BenchStatus};
use crate::plant_core::PlantCore;
use crate::realtime::Record;
use crossbeam_channel::Sender;
use dct_can::candump::CandumpWriter;
use dct_can::Bus;
use dct_rt::Policy;
use dct_signals::{CounterCheck, CounterStatus, Frame};
use std::collections::VecDeque;
use std::io::Write;
use std::time::{Duration, Instant};

/// Frames remembered for the error message of a silent TCU.
const LAST_FRAMES: usize = 8;

/// The candump log, stamped with simulated time (ns from tick 0); the first write error is
/// kept and the run goes on.
pub struct SimLog {
    out: Option<CandumpWriter<Box<dyn Write + Send>>>,
    iface: String,
    pub error: Option<String>,
}

impl SimLog {
    pub fn new(out: Box<dyn Write + Send>, iface: &str) -> Self {
        SimLog {
            out: Some(CandumpWriter::new(out)),
            iface: iface.to_string(),
            error: None,
        }
    }

    fn write(&mut self, t_us: u64, f: &Frame) {
        if let Some(w) = self.out.as_mut() {
            if let Err(e) = w.write(t_us * 1000, &self.iface, f) {
                self.error.get_or_insert(e.to_string());
            }
        }
    }

    pub fn finish(&mut self) -> Option<String> {
        if let Some(mut w) = self.out.take() {
            if let Err(e) = w.flush() {
                self.error.get_or_insert(e.to_string());
            }
        }
        self.error.clone()
    }
}

/// The bench's side of a virtual-time run.
pub struct Master<'a, B: BenchSide> {
    pub core: PlantCore<B>,
    bus: &'a dyn Bus,
    records: Option<Sender<Record>>,
    pub log: SimLog,
    ticks: u64,
    ticks_per_step: u64,
    step_us: u64,
    dt_s: f64,
    timeout: Duration,
    /// Polls for the TCU's frames before blocking (`[rt] virtual_poll_us`).
    poller: dct_can::PollThenBlock,
    /// What the watchdog does when the bench's supervision says the TCU is silent.
    silent_policy: Policy,
    enter_safe: bool,
    /// The silent-TCU policy is abort and the TCU went silent: the run stops after this step.
    pub aborted: bool,
    pending: Vec<Frame>,
    out: Vec<Frame>,
    counter: CounterCheck,
    tx_counter: u8,
    last_frames: VecDeque<String>,
    pub report: StepReport,
    pub shares: WallShares,
}

impl<'a, B: BenchSide> Master<'a, B> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        core: PlantCore<B>,
        bus: &'a dyn Bus,
        records: Sender<Record>,
        log: SimLog,
        ticks: u64,
        dt_s: f64,
        timeout: Duration,
        poll: Duration,
        silent_policy: Policy,
    ) -> Result<Self, String> {
        let tick_us = core.now_us(1);
        let step_us = protocol::STEP_US;
        if tick_us == 0 || !step_us.is_multiple_of(tick_us) {
            return Err(format!(
                "virtual time needs the step ({step_us} us, the DBC's SilStepTimeUs) to be a whole number of ticks ({tick_us} us)"
            ));
        }
        Ok(Master {
            core,
            bus,
            records: Some(records),
            log,
            ticks,
            ticks_per_step: step_us / tick_us,
            step_us,
            dt_s,
            timeout,
            poller: dct_can::PollThenBlock::new(poll),
            silent_policy,
            enter_safe: false,
            aborted: false,
            pending: Vec::with_capacity(64),
            out: Vec::with_capacity(32),
            counter: CounterCheck::new(),
            tx_counter: 0,
            last_frames: VecDeque::with_capacity(LAST_FRAMES),
            report: StepReport {
                step_us,
                ..StepReport::default()
            },
            shares: WallShares::default(),
        })
    }

    pub fn bus_name(&self) -> &str {
        self.bus.name()
    }

    /// Steps of the whole run (the last one may be short).
    pub fn steps(&self) -> u64 {
        self.ticks.div_ceil(self.ticks_per_step)
    }

    /// Closes the record queue: the writer finishes.
    pub fn close_records(&mut self) {
        self.records = None;
    }

    fn push(&mut self, r: Record) {
        // Blocking: in virtual time nobody is late, and nothing may be lost.
        let lost = match &self.records {
            Some(q) => q.send(r).is_err(),
            None => true,
        };
        self.report.records_lost += u64::from(lost);
    }

    fn seen(&mut self, dir: &str, t_us: u64, f: &Frame) {
        if self.last_frames.len() == LAST_FRAMES {
            self.last_frames.pop_front();
        }
        self.last_frames
            .push_back(format!("{dir} 0x{:03X} at {t_us} us", f.id));
    }

    fn send(&mut self, t_us: u64, f: &Frame, step: u64) -> Result<(), StepError> {
        let t0 = Instant::now();
        let r = self.bus.send(f);
        self.shares.bus += t0.elapsed();
        r.map_err(|e| StepError::Bus {
            step,
            why: e.to_string(),
        })?;
        self.log.write(t_us, f);
        self.seen("bench", t_us, f);
        self.report.bench_frames += 1;
        Ok(())
    }

    /// Waits for Ready (the handshake before step 0); other frames before it are dropped.
    pub fn handshake(&mut self) -> Result<(), StepError> {
        let started = Instant::now();
        loop {
            let left = self.timeout.saturating_sub(started.elapsed());
            let rx = self.bus.recv(left).map_err(|e| StepError::Bus {
                step: 0,
                why: e.to_string(),
            })?;
            let Some(rx) = rx else {
                return Err(StepError::NotReady {
                    waited_s: self.timeout.as_secs_f64(),
                    last_frames: self.last_frames.iter().cloned().collect(),
                });
            };
            self.log.write(0, &rx.frame);
            self.seen("tcu", 0, &rx.frame);
            if protocol::is_step_done(&rx.frame) {
                // Ready's alive counter is not checked: every Ready is the same frame
                // repeated (docs/bus.md); the check starts with StepDone(0).
                if let Ok(d) = protocol::decode_step_done(&rx.frame) {
                    if d.answer == Answer::Ready {
                        return Ok(());
                    }
                }
            }
        }
    }

    /// Computes the ticks of step `k` and sends the frames due in them.
    fn compute(&mut self, k: u64) -> Result<(), StepError> {
        let first = k * self.ticks_per_step;
        let end = (first + self.ticks_per_step).min(self.ticks);
        for f in std::mem::take(&mut self.pending) {
            self.core.apply(first, &f);
            self.push(Record::Frame {
                tick: first,
                frame: f,
            });
        }
        for t in first..end {
            let t0 = Instant::now();
            if self.enter_safe && !self.core.safe_state() {
                self.core.enter_safe_state();
                self.push(Record::SafeState { tick: t });
            }
            let step = self.core.step(t);
            let status = BenchStatus {
                sim_time_s: t as f64 * self.dt_s,
                deadline_misses: 0,
                state: if self.core.safe_state() {
                    BenchState::SafeState
                } else {
                    BenchState::Running
                },
            };
            let mut out = std::mem::take(&mut self.out);
            self.core
                .transmit(t, &step.driver, &status, &mut |f| out.push(f));
            let record = self.core.record(t, &step);
            self.push(Record::Tick(record));
            if self.core.bench().health().is_silent() {
                match self.silent_policy {
                    Policy::SafeState => self.enter_safe = true,
                    Policy::Abort => self.aborted = true,
                    Policy::Count | Policy::Warn => {}
                }
            }
            let now = self.core.now_us(t);
            self.shares.plant += t0.elapsed();
            for f in out.drain(..) {
                self.send(now, &f, k)?;
            }
            self.out = out;
        }
        self.report.ticks = end;
        Ok(())
    }

    /// Runs step `k`: its ticks, TimeSync(k), the TCU's answer.
    pub fn step(&mut self, k: u64) -> Result<(), StepError> {
        self.compute(k)?;
        self.no_frames_after_step_done(k)?;
        let t_us = (k + 1) * self.step_us;
        let sync = protocol::time_sync(k, self.step_us, false, self.tx_counter);
        self.tx_counter = (self.tx_counter + 1) & 0x0F;
        self.send(t_us, &sync, k)?;
        self.collect(k)?;
        self.report.steps += 1;
        Ok(())
    }

    /// The final TimeSync: the TCU exits without answering.
    pub fn finish(&mut self, k: u64) -> Result<(), StepError> {
        let sync = protocol::time_sync(k, self.step_us, true, self.tx_counter);
        self.send((k + 1) * self.step_us, &sync, k)
    }

    /// A StepDone that is not the answer awaited: ignored and counted, or a protocol error.
    fn other_answer(&mut self, k: u64, answer: Answer) -> Result<(), StepError> {
        match answer {
            Answer::Ready => self.report.ready_ignored += 1,
            Answer::Done { step, .. } if k > 0 && step == protocol::wire_step(k - 1) => {
                self.report.duplicates_ignored += 1
            }
            Answer::Done { step, .. } => {
                return Err(StepError::WrongStep {
                    expected: protocol::wire_step(k),
                    got: step,
                    sim_time_s: ((k + 1) * self.step_us) as f64 * 1e-6,
                })
            }
        }
        Ok(())
    }

    fn decode_answer(&mut self, k: u64, f: &Frame) -> Result<Answer, StepError> {
        let d = protocol::decode_step_done(f).map_err(|why| StepError::BadStepDone {
            step: k,
            why,
            frame: frame_text(f),
        })?;
        let is_done = matches!(d.answer, Answer::Done { .. });
        if is_done
            && !matches!(
                self.counter.check(d.counter),
                CounterStatus::Ok | CounterStatus::Initial
            )
        {
            self.report.counter_errors += 1;
        }
        Ok(d.answer)
    }

    /// Frames waiting before TimeSync(k) came after StepDone(k-1): only late answers (a
    /// duplicate, a Ready) may be there.
    fn no_frames_after_step_done(&mut self, k: u64) -> Result<(), StepError> {
        let t0 = Instant::now();
        while let Some(rx) = self.recv(Duration::ZERO, k)? {
            let t_us = k * self.step_us;
            self.log.write(t_us, &rx);
            if protocol::is_step_done(&rx) {
                let a = self.decode_answer(k, &rx)?;
                // Before TimeSync(k) an answer for k-1 is the duplicate one.
                self.other_answer(k, a)?;
            } else if !protocol::is_time_sync(&rx) {
                return Err(StepError::FrameAfterStepDone {
                    step: k.saturating_sub(1),
                    frame: frame_text(&rx),
                });
            }
        }
        self.shares.bus += t0.elapsed();
        Ok(())
    }

    fn recv(&mut self, wait: Duration, k: u64) -> Result<Option<Frame>, StepError> {
        match self.poller.recv(self.bus, wait) {
            Ok(r) => Ok(r.map(|r| r.frame)),
            Err(e) => Err(StepError::Bus {
                step: k,
                why: e.to_string(),
            }),
        }
    }

    /// Collects the TCU's frames until StepDone(k); checks their count.
    fn collect(&mut self, k: u64) -> Result<(), StepError> {
        let t_us = (k + 1) * self.step_us;
        let started = Instant::now();
        loop {
            let left = self.timeout.saturating_sub(started.elapsed());
            let Some(f) = self.recv(left, k)? else {
                return Err(StepError::NoAnswer {
                    step: k,
                    sim_time_s: t_us as f64 * 1e-6,
                    waited_s: self.timeout.as_secs_f64(),
                    last_frames: self.last_frames.iter().cloned().collect(),
                });
            };
            self.log.write(t_us, &f);
            self.seen("tcu", t_us, &f);
            if protocol::is_time_sync(&f) {
                continue;
            }
            if !protocol::is_step_done(&f) {
                self.pending.push(f);
                continue;
            }
            match self.decode_answer(k, &f)? {
                Answer::Done { step, frames } if step == protocol::wire_step(k) => {
                    self.shares.tcu_wait += started.elapsed();
                    self.report.tcu_frames += self.pending.len() as u64;
                    if usize::from(frames) != self.pending.len() {
                        return Err(StepError::FrameCount {
                            step: k,
                            expected: frames,
                            seen: self.pending.len(),
                        });
                    }
                    return Ok(());
                }
                other => self.other_answer(k, other)?,
            }
        }
    }
}

/// A frame as candump writes it: `7F1#0102...`.
pub fn frame_text(f: &Frame) -> String {
    let mut s = format!("{:03X}#", f.id);
    for b in f.data() {
        s.push_str(&format!("{b:02X}"));
    }
    s
}
