//! Bench faults of a real-time run: stretches where the sim thread ran so late that the
//! TCU may have timed out the bench's frames. A tick that starts `lag` late sends its frames
//! `lag` late; after an on-time frame the TCU then sees a gap of one cycle plus the lag, and
//! times the message out when that gap reaches its timeout. So a message of cycle `c` and
//! timeout `T` is lost once the lag reaches `T - c` (4 ms for the 2 ms `BENCH_ClutchFb` with
//! 3 cycles of timeout). From the first such tick on, what the TCU did is the bench's doing.
//!
//! [`StallWatch`] runs on the sim thread: it never allocates (a bounded list, preallocated;
//! episodes past it are counted) and keeps ticks and lags only; [`StallLog::bench_faults`]
//! names the timeouts crossed after the run.

use dct_can::{LateSend, PeerTimeout};
use dct_scenario::{BenchFault, BenchFaultSource};
use serde::Serialize;

/// Episodes kept per run; later ones are counted in [`StallLog::episodes_not_recorded`]
/// (the first one is what invalidates verdicts).
pub const MAX_STALL_EPISODES: usize = 256;

/// One stretch of ticks whose lag reached the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StallEpisode {
    pub start_tick: u64,
    /// Ticks in a row at or over the threshold.
    pub ticks: u64,
    /// The largest lag in it, simulated µs.
    pub max_lag_us: f64,
}

/// The sim thread's watch on its own lag.
#[derive(Debug)]
pub struct StallWatch {
    timeouts: Vec<PeerTimeout>,
    /// The smallest tolerated lag, simulated µs; infinite when the peer supervises nothing.
    threshold_us: f64,
    episodes: Vec<StallEpisode>,
    open: Option<StallEpisode>,
    not_recorded: u64,
    max_lag_us: f64,
}

impl StallWatch {
    /// Watches for lags the peer's supervision (`timeouts`, from [`dct_can::peer_timeouts`])
    /// cannot tolerate.
    pub fn new(timeouts: Vec<PeerTimeout>) -> Self {
        let threshold_us = dct_can::least_tolerant(&timeouts)
            .map_or(f64::INFINITY, |t| t.tolerated_lag_us() as f64);
        StallWatch {
            timeouts,
            threshold_us,
            episodes: Vec::with_capacity(MAX_STALL_EPISODES),
            open: None,
            not_recorded: 0,
            max_lag_us: 0.0,
        }
    }

    /// The reference TCU's supervision of the bench's frames (the embedded DBC's cycle
    /// times, its `timeout_cycles`): also what an external TCU is assumed to do.
    pub fn for_reference_tcu() -> anyhow::Result<Self> {
        Ok(Self::new(reference_tcu_timeouts()?))
    }

    /// The tick `tick` started `lag_us` (simulated µs) late. Never allocates.
    pub fn observe(&mut self, tick: u64, lag_us: f64) {
        self.max_lag_us = self.max_lag_us.max(lag_us);
        if lag_us >= self.threshold_us {
            let e = self.open.get_or_insert(StallEpisode {
                start_tick: tick,
                ticks: 0,
                max_lag_us: 0.0,
            });
            e.ticks += 1;
            e.max_lag_us = e.max_lag_us.max(lag_us);
        } else if let Some(e) = self.open.take() {
            self.close(e);
        }
    }

    fn close(&mut self, e: StallEpisode) {
        if self.episodes.len() < self.episodes.capacity() {
            self.episodes.push(e);
        } else {
            self.not_recorded += 1;
        }
    }

    /// Closes an open episode and gives the run's log (`tick_s`: simulated s per tick).
    pub fn finish(mut self, tick_s: f64) -> StallLog {
        if let Some(e) = self.open.take() {
            self.close(e);
        }
        StallLog {
            tolerated_lag_ms: self
                .threshold_us
                .is_finite()
                .then_some(self.threshold_us / 1e3),
            max_lag_ms: self.max_lag_us / 1e3,
            peer_timeouts: self.timeouts.iter().map(TimeoutEntry::from).collect(),
            episodes: self
                .episodes
                .iter()
                .map(|e| fault_of(e, &self.timeouts, tick_s))
                .collect(),
            episodes_not_recorded: self.not_recorded,
            late_sends_not_recorded: 0,
            late_receipts_not_recorded: 0,
        }
    }
}

/// The bench's cyclic messages as the reference TCU times them out (the embedded DBC's cycle
/// times, its `timeout_cycles`), the least tolerant first: what the stall detector of every
/// real-time run and `dct-bench doctor` judge a stall against.
pub fn reference_tcu_timeouts() -> anyhow::Result<Vec<PeerTimeout>> {
    let codec = dct_signals::Codec::embedded()?;
    let sup = dct_tcu::can_tcu::CanTcuConfig::default().supervision;
    Ok(dct_can::peer_timeouts(
        &codec,
        dct_signals::NODE_BENCH,
        &sup,
    ))
}

/// A supervised message of the peer, for summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeoutEntry {
    pub message: String,
    pub cycle_ms: f64,
    pub timeout_ms: f64,
    pub tolerated_lag_ms: f64,
}

impl From<&PeerTimeout> for TimeoutEntry {
    fn from(t: &PeerTimeout) -> Self {
        TimeoutEntry {
            message: t.message.clone(),
            cycle_ms: t.cycle_us as f64 / 1e3,
            timeout_ms: t.timeout_us as f64 / 1e3,
            tolerated_lag_ms: t.tolerated_lag_us() as f64 / 1e3,
        }
    }
}

fn fault_of(e: &StallEpisode, timeouts: &[PeerTimeout], tick_s: f64) -> BenchFault {
    BenchFault {
        start_s: e.start_tick as f64 * tick_s,
        length_s: e.ticks as f64 * tick_s,
        max_lag_ms: e.max_lag_us / 1e3,
        timeouts_crossed: timeouts
            .iter()
            .filter(|t| e.max_lag_us >= t.tolerated_lag_us() as f64)
            .map(|t| format!("{} {} ms", t.message, t.timeout_us as f64 / 1e3))
            .collect(),
        source: BenchFaultSource::Tick,
    }
}

/// Whether the tick at simulated `at_s` lies in one of the tick faults among `episodes`:
/// then the tick's own lateness explains a frame it sent or applied late.
pub fn in_tick_fault(episodes: &[BenchFault], at_s: f64) -> bool {
    episodes.iter().any(|e| {
        e.source == BenchFaultSource::Tick
            && at_s >= e.start_s - 1e-9
            && at_s <= e.start_s + e.length_s + 1e-9
    })
}

/// A frame of the bench's I/O, late: when the delay began and ended (simulated s), how
/// late it was (simulated ms), and the timeout it crossed (`"BENCH_ClutchFb 6 ms"`).
pub struct LateFrame {
    pub start_s: f64,
    pub end_s: f64,
    pub late_ms: f64,
    pub crossed: String,
}

/// Late frames, in the order given, as bench faults of `source`: a frame whose delay
/// began before the fault ahead of it ended joins that fault.
pub fn faults_of_late_frames(
    frames: impl IntoIterator<Item = LateFrame>,
    source: BenchFaultSource,
) -> Vec<BenchFault> {
    let mut faults: Vec<BenchFault> = Vec::new();
    for l in frames {
        match faults.last_mut() {
            Some(f) if l.start_s <= f.start_s + f.length_s => {
                f.length_s = f.length_s.max(l.end_s - f.start_s);
                f.max_lag_ms = f.max_lag_ms.max(l.late_ms);
                if !f.timeouts_crossed.contains(&l.crossed) {
                    f.timeouts_crossed.push(l.crossed);
                }
            }
            _ => faults.push(BenchFault {
                start_s: l.start_s,
                length_s: l.end_s - l.start_s,
                max_lag_ms: l.late_ms,
                timeouts_crossed: vec![l.crossed],
                source,
            }),
        }
    }
    faults
}

/// The `bench_faults` section of summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StallLog {
    /// The smallest lag (simulated ms) one of the TCU's timeouts cannot tolerate; `None`:
    /// the TCU supervises none of the bench's frames.
    pub tolerated_lag_ms: Option<f64>,
    /// The largest lag of any tick, simulated ms.
    pub max_lag_ms: f64,
    pub peer_timeouts: Vec<TimeoutEntry>,
    /// In time order.
    pub episodes: Vec<BenchFault>,
    /// Episodes after the first [`MAX_STALL_EPISODES`].
    pub episodes_not_recorded: u64,
    /// Late frames the link could not list ([`dct_can::MAX_LATE_SENDS`]), so not in
    /// `episodes`.
    pub late_sends_not_recorded: u64,
    /// TCU frames applied too late past [`super::late_receipts::MAX_LATE_RECEIPTS`], so
    /// not in `episodes`.
    pub late_receipts_not_recorded: u64,
}

impl StallLog {
    /// No episode and no lag: a virtual-time run, where the bench is the time master and so
    /// never late for the TCU.
    pub fn none() -> StallLog {
        StallLog {
            tolerated_lag_ms: None,
            max_lag_ms: 0.0,
            peer_timeouts: Vec::new(),
            episodes: Vec::new(),
            episodes_not_recorded: 0,
            late_sends_not_recorded: 0,
            late_receipts_not_recorded: 0,
        }
    }

    /// Adds the bench's frames that reached the bus late (the link's
    /// [`dct_can::LinkReport::late_sends`]) as [`BenchFaultSource::Link`] faults, except
    /// those a tick episode explains (queued by a tick that was itself that late). Late
    /// frames whose due times fall within the previous one's lateness are one fault. The
    /// episodes stay in time order.
    pub fn with_late_sends(mut self, late: &[LateSend], not_recorded: u64) -> StallLog {
        let mut rest: Vec<&LateSend> = late
            .iter()
            .filter(|l| !in_tick_fault(&self.episodes, l.due_s))
            .collect();
        rest.sort_by(|a, b| a.due_s.total_cmp(&b.due_s));
        let frames = rest.into_iter().map(|l| LateFrame {
            start_s: l.due_s,
            end_s: l.due_s + l.late_ms / 1e3,
            late_ms: l.late_ms,
            crossed: self.timeout_name(&l.message),
        });
        let faults = faults_of_late_frames(frames, BenchFaultSource::Link);
        self.add(faults);
        self.late_sends_not_recorded += not_recorded;
        self
    }

    /// Adds the TCU frames the bench applied too late
    /// ([`super::late_receipts::LateReceipts::finish`]); the episodes stay in time order.
    pub fn with_late_receipts(mut self, faults: Vec<BenchFault>, not_recorded: u64) -> StallLog {
        self.add(faults);
        self.late_receipts_not_recorded += not_recorded;
        self
    }

    fn add(&mut self, faults: Vec<BenchFault>) {
        self.episodes.extend(faults);
        self.episodes
            .sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
    }

    /// `"BENCH_ClutchFb 6 ms"`: the message with the TCU's timeout of it.
    fn timeout_name(&self, message: &str) -> String {
        match self.peer_timeouts.iter().find(|t| t.message == message) {
            Some(t) => format!("{} {} ms", t.message, t.timeout_ms),
            None => message.to_string(),
        }
    }

    /// The shortest TCU timeout, ms, and the cycle of its message.
    pub fn shortest_timeout_ms(&self) -> Option<(f64, f64)> {
        self.peer_timeouts
            .first()
            .map(|t| (t.timeout_ms, t.cycle_ms))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watch() -> StallWatch {
        StallWatch::for_reference_tcu().expect("embedded DBC")
    }

    #[test]
    fn a_lag_under_the_tolerance_is_no_fault_one_at_it_is() {
        let mut w = watch();
        // 2 ms frames with a 6 ms timeout: 4 ms late is the limit.
        for k in 0..100 {
            w.observe(k, if k == 50 { 3_999.0 } else { 10.0 });
        }
        let log = w.finish(1e-4);
        assert_eq!(log.tolerated_lag_ms, Some(4.0));
        assert!(log.episodes.is_empty(), "{log:?}");
        assert!((log.max_lag_ms - 3.999).abs() < 1e-12);

        let mut w = watch();
        for (k, lag) in [
            (10, 100.0),
            (11, 4_000.0),
            (12, 9_000.0),
            (13, 4_100.0),
            (14, 50.0),
        ] {
            w.observe(k, lag);
        }
        w.observe(20, 12_000.0); // open at the end of the run
        let log = w.finish(1e-4);
        assert_eq!(log.episodes.len(), 2);
        let f = &log.episodes[0];
        assert!((f.start_s - 11e-4).abs() < 1e-12 && (f.length_s - 3e-4).abs() < 1e-12);
        assert_eq!(f.max_lag_ms, 9.0);
        // 9 ms late crosses the 2 ms and 5 ms messages' timeouts (4 and 10 ms tolerated:
        // only the first), and more at 12 ms.
        assert_eq!(f.timeouts_crossed, vec!["BENCH_ClutchFb 6 ms".to_string()]);
        assert!(log.episodes[1].timeouts_crossed.len() >= 2);
        assert!(log.episodes[1]
            .timeouts_crossed
            .contains(&"BENCH_TransSpeeds 15 ms".to_string()));
    }

    #[test]
    fn episodes_past_the_bound_are_counted_not_stored() {
        let mut w = watch();
        let n = MAX_STALL_EPISODES as u64 + 5;
        for i in 0..n {
            w.observe(2 * i, 5_000.0);
            w.observe(2 * i + 1, 0.0);
        }
        let log = w.finish(1e-4);
        assert_eq!(log.episodes.len(), MAX_STALL_EPISODES);
        assert_eq!(log.episodes_not_recorded, 5);
    }

    fn late(message: &str, due_s: f64, late_ms: f64) -> LateSend {
        LateSend {
            message: message.into(),
            due_s,
            late_ms,
            tolerated_ms: 4.0,
            sent: true,
        }
    }

    #[test]
    fn frames_late_on_the_bus_from_on_time_ticks_are_bench_faults_of_the_link() {
        let mut w = watch();
        // Ticks 1000-1049 (0.1 s) start 6 ms late: a tick fault.
        for k in 0..2_000 {
            w.observe(
                k,
                if (1_000..1_050).contains(&k) {
                    6_000.0
                } else {
                    10.0
                },
            );
        }
        let log = w.finish(1e-4).with_late_sends(
            &[
                late("BENCH_ClutchFb", 0.1002, 6.1), // queued by a late tick: explained
                late("BENCH_ClutchFb", 0.0500, 4.5), // the ticks were on time: the link
                late("BENCH_ClutchFb", 0.0520, 5.0), // within the one before: the same
                late("BENCH_TransSpeeds", 0.0540, 11.0),
                late("BENCH_ClutchFb", 0.1800, 4.0), // a second one
            ],
            2,
        );
        let sources: Vec<_> = log.episodes.iter().map(|e| e.source).collect();
        use BenchFaultSource::{Link, Tick};
        assert_eq!(sources, vec![Link, Tick, Link], "{log:#?}");
        let first = &log.episodes[0];
        assert_eq!(first.start_s, 0.05);
        assert!(
            (first.length_s - 0.015).abs() < 1e-12,
            "until 54 ms + 11 ms"
        );
        assert_eq!(first.max_lag_ms, 11.0);
        assert_eq!(
            first.timeouts_crossed,
            vec!["BENCH_ClutchFb 6 ms", "BENCH_TransSpeeds 15 ms"]
        );
        assert_eq!(log.episodes[2].start_s, 0.18);
        assert_eq!(log.late_sends_not_recorded, 2);
        // No late frame: the log is the ticks' alone.
        let mut w = watch();
        w.observe(0, 10.0);
        assert!(w.finish(1e-4).with_late_sends(&[], 0).episodes.is_empty());
    }

    #[test]
    fn a_peer_that_supervises_nothing_is_never_faulted() {
        let mut w = StallWatch::new(vec![]);
        w.observe(0, 1e9);
        let log = w.finish(1e-4);
        assert!(log.episodes.is_empty() && log.tolerated_lag_ms.is_none());
    }
}
