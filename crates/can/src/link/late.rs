//! Frames that reached the bus later than the peer's supervision tolerates: the bench's
//! faults as the peer sees them on the wire.
//!
//! The sim thread's own lag is judged on the sim thread (a late tick sends late). But a
//! frame can also leave late from a tick that was on time: the tx thread woke late, the CPU
//! it shares was taken, or the interface was lost and the frame never left. The peer times
//! a message out when its gap reaches the timeout; after an on-time frame that gap is one
//! cycle plus the lateness, so a frame [`PeerTimeout::tolerated_lag_us`] late or more may have
//! been timed out. Lateness is measured from the release of the tick that queued the frame
//! ([`Due`]), so a frame that fault injection delays or drops on purpose is never late here.

use serde::Serialize;

use dct_signals::Codec;

use crate::supervision::PeerTimeout;

/// Late frames kept per run; later ones are counted
/// ([`super::LinkReport::late_sends_not_recorded`]).
pub const MAX_LATE_SENDS: usize = 256;

/// When a frame was meant to leave: the tick that queued it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Due {
    /// Simulated time of the tick, µs.
    pub sim_us: u64,
    /// The tick's release, ns on the link's clock.
    pub wall_ns: u64,
}

/// A frame that reached the bus (or, `sent` false, never did) past what the peer tolerates.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LateSend {
    /// The DBC's name of the message.
    pub message: String,
    /// Simulated time of the tick that queued it, s.
    pub due_s: f64,
    /// How late it reached the bus after its tick's release, simulated ms (for a frame
    /// never sent: until the link gave up on it, at the next frame sent or the run's end).
    pub late_ms: f64,
    /// What the peer tolerates for this message, simulated ms.
    pub tolerated_ms: f64,
    /// False: the frame was dropped (the interface was lost) and never reached the bus.
    pub sent: bool,
}

/// The tx thread's watch. Allocates when made; `sent`/`dropped` never allocate.
pub(super) struct LateWatch {
    /// Per message of the DBC (its index): the wall ns a frame may be late, when the peer
    /// supervises it.
    tolerated_ns: Vec<Option<u64>>,
    /// Per message: the oldest frame dropped since the last one sent.
    unsent: Vec<Option<Due>>,
    late: Vec<(usize, Due, u64, bool)>,
    not_recorded: u64,
    time_scale: f64,
}

impl LateWatch {
    /// Watches the messages of `timeouts` (their tolerance stretched by `time_scale` to
    /// wall time).
    pub(super) fn new(codec: &Codec, timeouts: &[PeerTimeout], time_scale: f64) -> Self {
        let tolerated_ns = codec
            .messages()
            .map(|m| {
                let t = timeouts.iter().find(|t| t.message == m.name())?;
                Some((t.tolerated_lag_us() as f64 * 1e3 * time_scale) as u64)
            })
            .collect::<Vec<_>>();
        let n = tolerated_ns.len();
        let watched = tolerated_ns.iter().any(Option::is_some);
        LateWatch {
            tolerated_ns,
            unsent: vec![None; n],
            late: Vec::with_capacity(if watched { MAX_LATE_SENDS } else { 0 }),
            not_recorded: 0,
            time_scale,
        }
    }

    /// A frame of message `index`, due `due`, reached the bus at `now_ns`. The gap before
    /// it began at the oldest frame of the message dropped since the last sent.
    pub(super) fn sent(&mut self, index: usize, due: Option<Due>, now_ns: u64) {
        let oldest = self.unsent.get_mut(index).and_then(Option::take);
        match oldest {
            Some(d) => self.judge(index, d, now_ns, false),
            None => {
                if let Some(d) = due {
                    self.judge(index, d, now_ns, true)
                }
            }
        }
    }

    /// A frame of message `index`, due `due`, was dropped (the interface is lost).
    pub(super) fn dropped(&mut self, index: usize, due: Option<Due>) {
        if let (Some(slot), Some(d)) = (self.unsent.get_mut(index), due) {
            slot.get_or_insert(d);
        }
    }

    fn judge(&mut self, index: usize, due: Due, now_ns: u64, sent: bool) {
        let Some(Some(tolerated)) = self.tolerated_ns.get(index).copied() else {
            return;
        };
        let late_ns = now_ns.saturating_sub(due.wall_ns);
        if late_ns < tolerated {
            return;
        }
        if self.late.len() < self.late.capacity() {
            self.late.push((index, due, late_ns, sent));
        } else {
            self.not_recorded += 1;
        }
    }

    /// Frames still dropped at the end (`now_ns`) are judged; the late frames, named.
    pub(super) fn finish(mut self, codec: &Codec, now_ns: u64) -> (Vec<LateSend>, u64) {
        for index in 0..self.unsent.len() {
            if let Some(d) = self.unsent[index].take() {
                self.judge(index, d, now_ns, false);
            }
        }
        let names: Vec<&str> = codec.messages().map(|m| m.name()).collect();
        let sim_ms = |wall_ns: u64| wall_ns as f64 / 1e6 / self.time_scale;
        let late = self
            .late
            .iter()
            .map(|&(index, due, late_ns, sent)| LateSend {
                message: names.get(index).copied().unwrap_or("?").to_string(),
                due_s: due.sim_us as f64 / 1e6,
                late_ms: sim_ms(late_ns),
                tolerated_ms: sim_ms(self.tolerated_ns[index].unwrap_or(0)),
                sent,
            })
            .collect();
        (late, self.not_recorded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clutch_fb() -> (Codec, usize, Vec<PeerTimeout>) {
        let codec = Codec::embedded().expect("embedded DBC");
        let index = codec
            .messages()
            .position(|m| m.name() == "BENCH_ClutchFb")
            .expect("BENCH_ClutchFb");
        let timeouts = vec![PeerTimeout {
            message: "BENCH_ClutchFb".into(),
            cycle_us: 2_000,
            timeout_us: 6_000,
        }];
        (codec, index, timeouts)
    }

    fn due(sim_us: u64, wall_ns: u64) -> Option<Due> {
        Some(Due { sim_us, wall_ns })
    }

    #[test]
    fn a_frame_at_the_tolerance_is_late_one_under_it_is_not() {
        let (codec, i, timeouts) = clutch_fb();
        let mut w = LateWatch::new(&codec, &timeouts, 1.0);
        w.sent(i, due(10_000, 1_000_000), 1_000_000 + 3_999_000);
        w.sent(i, due(12_000, 3_000_000), 3_000_000 + 4_000_000);
        w.sent(i, None, 99_000_000_000); // no due time (not the bench's frames): not judged
        let (late, not_recorded) = w.finish(&codec, 0);
        assert_eq!(not_recorded, 0);
        assert_eq!(
            late,
            vec![LateSend {
                message: "BENCH_ClutchFb".into(),
                due_s: 0.012,
                late_ms: 4.0,
                tolerated_ms: 4.0,
                sent: true,
            }]
        );
    }

    #[test]
    fn the_tolerance_and_the_lateness_are_scaled_to_simulated_time() {
        let (codec, i, timeouts) = clutch_fb();
        let mut w = LateWatch::new(&codec, &timeouts, 50.0);
        // 150 ms of wall time at scale 50 is 3 ms simulated: tolerated.
        w.sent(i, due(0, 0), 150_000_000);
        // 250 ms wall, 5 ms simulated: not.
        w.sent(i, due(2_000, 100_000_000), 350_000_000);
        let (late, _) = w.finish(&codec, 0);
        assert_eq!(late.len(), 1);
        assert!((late[0].late_ms - 5.0).abs() < 1e-9 && (late[0].tolerated_ms - 4.0).abs() < 1e-9);
    }

    #[test]
    fn frames_dropped_on_a_lost_interface_count_from_the_first_dropped() {
        let (codec, i, timeouts) = clutch_fb();
        let mut w = LateWatch::new(&codec, &timeouts, 1.0);
        // The interface is lost: three frames dropped; the next one goes out 7 ms after
        // the first dropped one was due, itself on time.
        w.dropped(i, due(20_000, 20_000_000));
        w.dropped(i, due(22_000, 22_000_000));
        w.dropped(i, due(24_000, 24_000_000));
        w.sent(i, due(26_000, 26_000_000), 27_000_000);
        // Lost again until the end of the run.
        w.dropped(i, due(40_000, 40_000_000));
        let (late, _) = w.finish(&codec, 50_000_000);
        assert_eq!(late.len(), 2, "{late:?}");
        assert_eq!((late[0].due_s, late[0].sent), (0.020, false));
        assert!((late[0].late_ms - 7.0).abs() < 1e-9);
        assert_eq!((late[1].due_s, late[1].late_ms), (0.040, 10.0));
        // A short loss (one frame) is tolerated.
        let mut w = LateWatch::new(&codec, &timeouts, 1.0);
        w.dropped(i, due(20_000, 20_000_000));
        w.sent(i, due(22_000, 22_000_000), 22_100_000);
        assert!(w.finish(&codec, 0).0.is_empty());
    }

    #[test]
    fn unwatched_messages_and_a_full_list_keep_no_more() {
        let (codec, i, timeouts) = clutch_fb();
        let mut w = LateWatch::new(&codec, &[], 1.0);
        w.sent(i, due(0, 0), 1_000_000_000);
        assert!(
            w.finish(&codec, 0).0.is_empty(),
            "the peer supervises nothing"
        );
        let mut w = LateWatch::new(&codec, &timeouts, 1.0);
        for k in 0..MAX_LATE_SENDS as u64 + 3 {
            w.sent(i, due(k, k * 10_000_000), k * 10_000_000 + 5_000_000);
        }
        let (late, not_recorded) = w.finish(&codec, 0);
        assert_eq!((late.len(), not_recorded), (MAX_LATE_SENDS, 3));
    }
}
