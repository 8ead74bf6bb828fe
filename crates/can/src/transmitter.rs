//! One node's transmit side on the simulation thread: schedule, alive counters, faults,
//! and a fixed-capacity delay line. No allocation after construction.

use std::sync::Arc;

use serde::Serialize;

use dct_signals::{Codec, Frame, MessageHandle, Payload};

use crate::fault::{FaultConfig, FaultConfigError, FaultInjector};
use crate::schedule::TxSchedule;

/// Frames a delay fault may hold at once; more are dropped and counted.
pub const DELAY_LINE_CAPACITY: usize = 512;

/// Counts of what the transmitter did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TxCounts {
    /// Frames handed to `emit` (copies and delayed frames included).
    pub emitted: u64,
    /// Values clamped or invalid while filling payloads.
    pub flagged_values: u64,
    pub dropped_by_fault: u64,
    pub delayed_by_fault: u64,
    pub repeated_by_fault: u64,
    /// Delayed frames lost because the delay line was full.
    pub delay_line_overflow: u64,
}

/// Builds, protects and schedules the frames of one node.
pub struct Transmitter {
    schedule: TxSchedule,
    builder: Builder,
}

/// Everything but the schedule, so that the schedule's callback may borrow it.
struct Builder {
    codec: Arc<Codec>,
    counters: Vec<u8>,
    faults: FaultInjector,
    delayed: Vec<(u64, Frame)>,
    counts: TxCounts,
}

impl Transmitter {
    /// Every periodic message `node` sends, with `faults` applied to them.
    pub fn new(
        codec: Arc<Codec>,
        node: &str,
        faults: &FaultConfig,
    ) -> Result<Self, FaultConfigError> {
        let injector = FaultInjector::new(&codec, node, faults)?;
        Ok(Self {
            schedule: TxSchedule::for_node(&codec, node),
            builder: Builder {
                counters: vec![0; codec.len()],
                faults: injector,
                delayed: Vec::with_capacity(DELAY_LINE_CAPACITY),
                counts: TxCounts::default(),
                codec,
            },
        })
    }

    pub fn codec(&self) -> &Arc<Codec> {
        &self.builder.codec
    }

    pub fn schedule(&self) -> &TxSchedule {
        &self.schedule
    }

    pub fn counts(&self) -> TxCounts {
        self.builder.counts
    }

    /// The simulated time this transmitter next emits a frame at the earliest, µs: the next
    /// periodic message or delayed frame due (a fault may still drop it). None when it has
    /// nothing periodic and nothing delayed. A sender's link may sleep until then.
    pub fn next_due_us(&self) -> Option<u64> {
        let delayed = self.builder.delayed.iter().map(|(due, _)| *due);
        delayed.chain(self.schedule.next_due_us()).min()
    }

    /// One tick at simulated time `now_us`: releases delayed frames now due, then builds
    /// every message due (`fill` writes its signals) and hands the frames to `emit`.
    pub fn tick(
        &mut self,
        now_us: u64,
        mut fill: impl FnMut(MessageHandle, &mut Payload),
        mut emit: impl FnMut(Frame),
    ) {
        self.builder.release(now_us, &mut emit);
        let builder = &mut self.builder;
        self.schedule.poll(now_us, |msg| {
            builder.send(now_us, msg, &mut fill, &mut emit)
        });
    }

    /// Builds and sends one message now, outside the schedule (event-driven frames).
    pub fn send(
        &mut self,
        now_us: u64,
        msg: MessageHandle,
        mut fill: impl FnMut(MessageHandle, &mut Payload),
        mut emit: impl FnMut(Frame),
    ) {
        self.builder.send(now_us, msg, &mut fill, &mut emit);
    }
}

impl Builder {
    fn send(
        &mut self,
        now_us: u64,
        msg: MessageHandle,
        fill: &mut impl FnMut(MessageHandle, &mut Payload),
        emit: &mut impl FnMut(Frame),
    ) {
        let Some(slot) = self.counters.get_mut(msg.index()) else {
            return;
        };
        let mut payload = self.codec.payload(msg);
        fill(msg, &mut payload);
        self.counts.flagged_values += u64::from(payload.flagged());
        self.faults.apply_signals(&self.codec, now_us, &mut payload);
        let counter = *slot;
        *slot = (counter + 1) & 0x0F;
        let counter = self.faults.counter(msg, now_us, counter);
        let mut frame = self.codec.seal(&payload, counter);
        let d = self
            .faults
            .apply_frame(&self.codec, msg, now_us, &mut frame);
        if d.drop {
            self.counts.dropped_by_fault += 1;
            return;
        }
        let copies = 1 + d.copies;
        self.counts.repeated_by_fault += u64::from(d.copies);
        if d.delay_us > 0 {
            self.counts.delayed_by_fault += 1;
            for _ in 0..copies {
                if self.delayed.len() < DELAY_LINE_CAPACITY {
                    self.delayed.push((now_us + d.delay_us, frame));
                } else {
                    self.counts.delay_line_overflow += 1;
                }
            }
            return;
        }
        for _ in 0..copies {
            self.counts.emitted += 1;
            emit(frame);
        }
    }

    fn release(&mut self, now_us: u64, emit: &mut impl FnMut(Frame)) {
        // `retain` keeps the order of insertion, which is send order.
        let counts = &mut self.counts;
        self.delayed.retain(|(due, frame)| {
            if *due <= now_us {
                counts.emitted += 1;
                emit(*frame);
                false
            } else {
                true
            }
        });
    }
}
