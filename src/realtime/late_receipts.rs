//! TCU frames the bench applied later than its own supervision tolerates: the bench's
//! receive path (its rx thread, or a tick late within the stall tolerance) may then have
//! timed the TCU out for the bench's own delay.
//!
//! The bench supervises each TCU message by the simulated time it applies its frames. A
//! frame that arrived on time but reached the sim thread `d` late makes the gap the bench
//! sees one cycle plus `d`; from `d` = timeout - cycle the bench may call the TCU silent
//! (its fallback, the watchdog's safe state) while the TCU was sending. The delay is
//! measured from the frame's bus timestamp (its arrival) to the start of the tick that
//! applied it. [`LateReceipts`] runs on the sim thread: preallocated, it never allocates.

use crate::realtime::stall_watch::{faults_of_late_frames, in_tick_fault, LateFrame};
use dct_can::PeerTimeout;
use dct_scenario::{BenchFault, BenchFaultSource};
use dct_signals::Frame;

/// Late receipts kept per run; later ones are counted.
pub const MAX_LATE_RECEIPTS: usize = 256;

/// One watched TCU message.
#[derive(Debug, Clone)]
struct Watched {
    id: u32,
    extended: bool,
    /// How late (simulated us) the bench may apply its frame.
    tolerated_us: u64,
    /// The same in wall ns, at the run's time scale.
    tolerated_ns: u64,
    /// `"TCU_ClutchCmd 6 ms"`: the message and the bench's timeout of it.
    name: String,
}

/// A TCU frame applied too late.
#[derive(Debug, Clone, Copy)]
struct Late {
    watched: usize,
    tick: u64,
    delay_ns: u64,
}

/// The sim thread's watch on how late it applies the TCU's frames.
#[derive(Debug)]
pub struct LateReceipts {
    watched: Vec<Watched>,
    late: Vec<Late>,
    not_recorded: u64,
    time_scale: f64,
}

impl LateReceipts {
    /// Watches the messages of `supervised` (the bench side's, with their frame ids),
    /// their tolerance stretched by `time_scale` to wall time.
    pub fn new(supervised: &[(PeerTimeout, u32, bool)], time_scale: f64) -> Self {
        let watched = supervised
            .iter()
            .map(|(t, id, extended)| Watched {
                id: *id,
                extended: *extended,
                tolerated_us: t.tolerated_lag_us(),
                tolerated_ns: 0,
                name: format!("{} {} ms", t.message, t.timeout_us as f64 / 1e3),
            })
            .collect::<Vec<_>>();
        let capacity = if watched.is_empty() {
            0
        } else {
            MAX_LATE_RECEIPTS
        };
        let mut receipts = LateReceipts {
            watched,
            late: Vec::with_capacity(capacity),
            not_recorded: 0,
            time_scale: 1.0,
        };
        receipts.set_time_scale(time_scale);
        receipts
    }

    /// Judges against the tolerances stretched by `time_scale` (wall / simulated) from now on.
    pub fn set_time_scale(&mut self, time_scale: f64) {
        self.time_scale = time_scale;
        for w in &mut self.watched {
            w.tolerated_ns = (w.tolerated_us as f64 * 1e3 * time_scale) as u64;
        }
    }

    /// A frame that arrived at `arrival_ns` was applied in `tick`, which started at
    /// `applied_ns` (wall ns on one clock). Never allocates.
    pub fn on_frame(&mut self, tick: u64, frame: &Frame, arrival_ns: u64, applied_ns: u64) {
        let Some(watched) = self
            .watched
            .iter()
            .position(|w| w.id == frame.id && w.extended == frame.extended)
        else {
            return;
        };
        let delay_ns = applied_ns.saturating_sub(arrival_ns);
        if delay_ns < self.watched[watched].tolerated_ns {
            return;
        }
        if self.late.len() < self.late.capacity() {
            self.late.push(Late {
                watched,
                tick,
                delay_ns,
            });
        } else {
            self.not_recorded += 1;
        }
    }

    /// The late receipts as bench faults of [`BenchFaultSource::Receive`] (`tick_s`:
    /// simulated s per tick), one per stretch of receipts each applied within the delay
    /// of the one before, leaving out those applied in a tick of `tick_faults` (the tick's
    /// own lateness explains them); and the receipts past [`MAX_LATE_RECEIPTS`].
    pub fn finish(&self, tick_s: f64, tick_faults: &[BenchFault]) -> (Vec<BenchFault>, u64) {
        let frames = self.late.iter().filter_map(|l| {
            let at_s = l.tick as f64 * tick_s;
            if in_tick_fault(tick_faults, at_s) {
                return None;
            }
            let delay_ms = l.delay_ns as f64 / 1e6 / self.time_scale;
            Some(LateFrame {
                // It arrived `delay` before it was applied: the bench's delay began then.
                start_s: (at_s - delay_ms / 1e3).max(0.0),
                end_s: at_s,
                late_ms: delay_ms,
                crossed: self.watched[l.watched].name.clone(),
            })
        });
        let faults = faults_of_late_frames(frames, BenchFaultSource::Receive);
        (faults, self.not_recorded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clutch_cmd() -> (Vec<(PeerTimeout, u32, bool)>, Frame) {
        let timeout = PeerTimeout {
            message: "TCU_ClutchCmd".into(),
            cycle_us: 2_000,
            timeout_us: 6_000,
        };
        let frame = Frame::new(0x100, false, false, &[0; 8]).expect("frame");
        (vec![(timeout, 0x100, false)], frame)
    }

    #[test]
    fn a_frame_applied_at_the_tolerance_is_a_fault_one_under_it_is_not() {
        let (supervised, frame) = clutch_cmd();
        let mut w = LateReceipts::new(&supervised, 1.0);
        // Tick 1000 (0.1 s) applies a frame that arrived 3.9 ms before: tolerated.
        w.on_frame(1_000, &frame, 96_100_000, 100_000_000);
        // Tick 2000 (0.2 s) one that arrived 4.5 ms before; tick 2010 one 4 ms before.
        w.on_frame(2_000, &frame, 195_500_000, 200_000_000);
        w.on_frame(2_010, &frame, 197_000_000, 201_000_000);
        // Another message is not watched.
        let other = Frame::new(0x2A0, false, false, &[0; 8]).expect("frame");
        w.on_frame(3_000, &other, 0, 300_000_000);
        let (faults, not_recorded) = w.finish(1e-4, &[]);
        assert_eq!(not_recorded, 0);
        assert_eq!(faults.len(), 1, "{faults:?}");
        let f = &faults[0];
        assert_eq!(f.source, BenchFaultSource::Receive);
        assert!((f.start_s - 0.1955).abs() < 1e-9, "{f:?}");
        assert!((f.length_s - 0.0055).abs() < 1e-9, "until tick 2010: {f:?}");
        assert!((f.max_lag_ms - 4.5).abs() < 1e-9);
        assert_eq!(f.timeouts_crossed, vec!["TCU_ClutchCmd 6 ms".to_string()]);
        // Applied by ticks that were themselves that late: the tick fault says it all.
        let stall = BenchFault {
            start_s: 0.199,
            length_s: 0.003,
            ..BenchFault::default()
        };
        assert!(w.finish(1e-4, &[stall]).0.is_empty());
    }

    #[test]
    fn the_tolerance_is_wall_time_at_the_runs_scale_and_the_list_is_bounded() {
        let (supervised, frame) = clutch_cmd();
        let mut w = LateReceipts::new(&supervised, 50.0);
        // 150 ms wall at scale 50: 3 ms simulated, tolerated.
        w.on_frame(100, &frame, 0, 150_000_000);
        assert!(w.finish(1e-4, &[]).0.is_empty());
        for k in 0..MAX_LATE_RECEIPTS as u64 + 2 {
            w.on_frame(k * 1000, &frame, 0, 250_000_000);
        }
        assert_eq!(w.finish(1e-4, &[]).1, 2);
        assert!(LateReceipts::new(&[], 1.0).late.capacity() == 0);
        // Built at scale 1, then told the run's scale: the same 150 ms is tolerated.
        let mut w = LateReceipts::new(&supervised, 1.0);
        w.set_time_scale(50.0);
        w.on_frame(100, &frame, 0, 150_000_000);
        assert!(w.finish(1e-4, &[]).0.is_empty());
        w.on_frame(200, &frame, 0, 250_000_000);
        let (faults, _) = w.finish(1e-4, &[]);
        assert!((faults[0].max_lag_ms - 5.0).abs() < 1e-9, "{faults:?}");
    }
}
