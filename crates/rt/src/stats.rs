//! Per-tick timing statistics, recorded on the sim thread. Every buffer is allocated up
//! front; recording a tick only writes into them (no allocation, no lock, no syscall).

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// At most this many missed tick numbers are kept (the report's `miss_ticks`).
pub const MISS_TICKS_KEPT: usize = 1000;
/// Points of the latency-over-run series (bounded: blocks double when it fills).
pub const SERIES_POINTS: usize = 2048;
/// Longest value the histograms resolve, ns (1 h); longer ones saturate.
const HIST_MAX_NS: u64 = 3_600_000_000_000;

/// The timing of one tick, wall ns on the loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickSample {
    pub tick: u64,
    /// When the tick was due to start.
    pub release_ns: u64,
    /// When it started (after the wait, or at once when behind).
    pub wake_ns: u64,
    /// When the task returned.
    pub end_ns: u64,
    /// The next release: finishing after it is a deadline miss.
    pub deadline_ns: u64,
    /// False when the release had already passed when the loop came to wait: the loop
    /// is behind and catching up.
    pub waited: bool,
}

impl TickSample {
    pub fn wake_latency_ns(&self) -> u64 {
        self.wake_ns.saturating_sub(self.release_ns)
    }
    pub fn exec_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.wake_ns)
    }
    pub fn turnaround_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.release_ns)
    }
    pub fn missed(&self) -> bool {
        self.end_ns > self.deadline_ns
    }
}

/// {min, mean, p50, p99, p999, max} of one quantity, us.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Summary {
    pub min: f64,
    pub mean: f64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

/// One bin of a log-spaced histogram for plots: [lo_us, hi_us) holds `count` ticks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HistBin {
    pub lo_us: f64,
    pub hi_us: f64,
    pub count: u64,
}

/// One point of latency over the run: the worst of a block of ticks.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LatencyPoint {
    /// Simulated time of the block's first tick, s.
    pub t_s: f64,
    pub ticks: u64,
    pub max_wake_latency_us: f64,
    pub max_exec_us: f64,
    pub max_turnaround_us: f64,
    pub misses: u64,
}

/// How far behind the loop fell and for how long.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CatchUp {
    /// Stretches of ticks started without waiting because the release had passed.
    pub episodes: u64,
    /// Ticks started behind schedule, over the run.
    pub behind_ticks: u64,
    /// The longest stretch, ticks.
    pub longest_ticks: u64,
    /// The longest stretch, wall us from its first late release to the release of the
    /// first tick that could wait again.
    pub longest_us: f64,
}

/// The cyclictest-style histogram: one-us buckets of wake latency plus overflows.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CyclicHistogram {
    /// counts[i] = ticks whose wake latency was in [i, i+1) us.
    pub counts: Vec<u64>,
    pub overflows: u64,
    /// Tick numbers of the first overflows (as many as there are buckets, like cyclictest).
    pub overflow_ticks: Vec<u64>,
    /// Integer us (cyclictest's units): min, last ("Act"), mean, max.
    pub min_us: u64,
    pub act_us: u64,
    pub avg_us: u64,
    pub max_us: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Block {
    first_tick: u64,
    ticks: u64,
    max_wake_ns: u64,
    max_exec_ns: u64,
    max_turnaround_ns: u64,
    misses: u64,
}

impl Block {
    fn merge(a: Block, b: Block) -> Block {
        Block {
            first_tick: a.first_tick,
            ticks: a.ticks + b.ticks,
            max_wake_ns: a.max_wake_ns.max(b.max_wake_ns),
            max_exec_ns: a.max_exec_ns.max(b.max_exec_ns),
            max_turnaround_ns: a.max_turnaround_ns.max(b.max_turnaround_ns),
            misses: a.misses + b.misses,
        }
    }
}

/// Latency over the run in bounded memory: blocks of `block_ticks`, and when the buffer
/// fills, neighbours merge and the block length doubles.
#[derive(Debug)]
struct LatencySeries {
    points: Vec<Block>,
    cur: Block,
    block_ticks: u64,
}

impl LatencySeries {
    fn new() -> Self {
        LatencySeries {
            points: Vec::with_capacity(SERIES_POINTS),
            cur: Block::default(),
            block_ticks: 1,
        }
    }

    fn record(&mut self, s: &TickSample) {
        if self.cur.ticks == 0 {
            self.cur.first_tick = s.tick;
        }
        let c = &mut self.cur;
        c.ticks += 1;
        c.max_wake_ns = c.max_wake_ns.max(s.wake_latency_ns());
        c.max_exec_ns = c.max_exec_ns.max(s.exec_ns());
        c.max_turnaround_ns = c.max_turnaround_ns.max(s.turnaround_ns());
        c.misses += u64::from(s.missed());
        if c.ticks >= self.block_ticks {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if self.cur.ticks == 0 {
            return;
        }
        if self.points.len() == SERIES_POINTS {
            // Halve in place: capacity is kept, nothing is allocated.
            let half = SERIES_POINTS / 2;
            for i in 0..half {
                self.points[i] = Block::merge(self.points[2 * i], self.points[2 * i + 1]);
            }
            self.points.truncate(half);
            self.block_ticks *= 2;
        }
        self.points.push(self.cur);
        self.cur = Block::default();
    }

    fn points(&self, period_s: f64) -> Vec<LatencyPoint> {
        let us = |ns: u64| ns as f64 / 1e3;
        self.points
            .iter()
            .chain((self.cur.ticks > 0).then_some(&self.cur))
            .map(|b| LatencyPoint {
                t_s: b.first_tick as f64 * period_s,
                ticks: b.ticks,
                max_wake_latency_us: us(b.max_wake_ns),
                max_exec_us: us(b.max_exec_ns),
                max_turnaround_us: us(b.max_turnaround_ns),
                misses: b.misses,
            })
            .collect()
    }
}

/// Durations of one kind, one per tick: a histogram with exact min, max and mean beside it
/// (hdrhistogram rounds those), summed up as a [`Summary`] (what timing.json gives for
/// `exec_us`). Allocates its fixed table (~256 kB) when made; `record` never allocates, so
/// the sim thread may time a part of its tick with one.
#[derive(Debug)]
pub struct Quantity {
    hist: Histogram<u64>,
    min_ns: u64,
    max_ns: u64,
    sum_ns: u128,
}

impl Default for Quantity {
    fn default() -> Self {
        Self::new()
    }
}

impl Quantity {
    pub fn new() -> Self {
        // 1 ns .. 1 h at 3 significant digits: a fixed ~256 kB table, never resized.
        let mut hist = match Histogram::new_with_bounds(1, HIST_MAX_NS, 3) {
            Ok(h) => h,
            // The bounds are constants known to be valid.
            Err(e) => unreachable!("hdrhistogram bounds: {e:?}"),
        };
        // Touch every page now, so that no record takes a page fault (calloc'd memory is
        // mapped lazily; with mlockall it is already resident, without it this helps).
        hist.reset();
        Quantity {
            hist,
            min_ns: u64::MAX,
            max_ns: 0,
            sum_ns: 0,
        }
    }

    /// One duration, ns.
    pub fn record(&mut self, v_ns: u64) {
        self.hist.saturating_record(v_ns);
        self.min_ns = self.min_ns.min(v_ns);
        self.max_ns = self.max_ns.max(v_ns);
        self.sum_ns += u128::from(v_ns);
    }

    /// How many were recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The figures, us; all 0 when nothing was recorded.
    pub fn summary(&self) -> Summary {
        let n = self.hist.len();
        if n == 0 {
            return Summary::default();
        }
        let us = |ns: u64| ns as f64 / 1e3;
        // Quantiles come from hdrhistogram (0.1 % resolution), capped by the exact max.
        let q = |p: f64| us(self.hist.value_at_quantile(p).min(self.max_ns));
        Summary {
            min: us(self.min_ns),
            mean: self.sum_ns as f64 / n as f64 / 1e3,
            p50: q(0.5),
            p99: q(0.99),
            p999: q(0.999),
            max: us(self.max_ns),
        }
    }

    /// Log-spaced bins from 0.1 us, ratio 1.25 (about 80 bins from 0.1 us to 1 s).
    fn log_bins(&self) -> Vec<HistBin> {
        const FIRST_NS: f64 = 100.0;
        const RATIO: f64 = 1.25;
        let index = |v: u64| -> usize {
            if (v as f64) < FIRST_NS {
                0
            } else {
                1 + ((v as f64 / FIRST_NS).ln() / RATIO.ln()).floor() as usize
            }
        };
        let mut counts: Vec<u64> = Vec::new();
        for it in self.hist.iter_recorded() {
            // Clamp hdrhistogram's bucket edge to the exact max so no bin lies beyond it.
            let v = it.value_iterated_to().min(self.max_ns);
            let i = index(v);
            if counts.len() <= i {
                counts.resize(i + 1, 0);
            }
            counts[i] += it.count_at_value();
        }
        counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &count)| {
                let (lo, hi) = if i == 0 {
                    (0.0, FIRST_NS)
                } else {
                    (
                        FIRST_NS * RATIO.powi(i as i32 - 1),
                        FIRST_NS * RATIO.powi(i as i32),
                    )
                };
                HistBin {
                    lo_us: lo / 1e3,
                    hi_us: hi / 1e3,
                    count,
                }
            })
            .collect()
    }
}

/// Everything the loop learns about its own timing.
#[derive(Debug)]
pub struct TimingRecorder {
    ticks: u64,
    wake: Quantity,
    exec: Quantity,
    turnaround: Quantity,
    cyclic: Vec<u64>,
    cyclic_overflows: u64,
    cyclic_overflow_ticks: Vec<u64>,
    last_wake_ns: u64,
    misses: u64,
    miss_ticks: Vec<u64>,
    current_miss_run: u64,
    max_miss_run: u64,
    long_miss_runs: u64,
    long_run_threshold: u64,
    max_lag_ns: u64,
    behind_since: Option<(u64, u64)>,
    catch_up: CatchUp,
    longest_behind_ns: u64,
    last_release_ns: u64,
    series: LatencySeries,
}

impl TimingRecorder {
    /// `histogram_buckets_us`: one-us buckets of the cyclictest histogram.
    /// `long_run_threshold`: a run of this many consecutive misses counts as "long"
    /// (the watchdog's consecutive-miss condition).
    pub fn new(histogram_buckets_us: u32, long_run_threshold: u64) -> Self {
        let buckets = histogram_buckets_us as usize;
        let mut r = TimingRecorder {
            ticks: 0,
            wake: Quantity::new(),
            exec: Quantity::new(),
            turnaround: Quantity::new(),
            cyclic: vec![0; buckets],
            cyclic_overflows: 0,
            cyclic_overflow_ticks: Vec::with_capacity(buckets),
            last_wake_ns: 0,
            misses: 0,
            miss_ticks: Vec::with_capacity(MISS_TICKS_KEPT),
            current_miss_run: 0,
            max_miss_run: 0,
            long_miss_runs: 0,
            long_run_threshold: long_run_threshold.max(1),
            max_lag_ns: 0,
            behind_since: None,
            catch_up: CatchUp::default(),
            longest_behind_ns: 0,
            last_release_ns: 0,
            series: LatencySeries::new(),
        };
        r.prefault();
        r
    }

    /// Touch every page now, so the first ticks take no page faults (calloc'd memory
    /// is mapped lazily; with mlockall it is already resident, without it this helps). The
    /// quantities touch their own ([`Quantity::new`]).
    fn prefault(&mut self) {
        for c in self.cyclic.iter_mut() {
            *c = std::hint::black_box(0);
        }
    }

    /// Record one tick. No allocation: every push is within preallocated capacity.
    pub fn record(&mut self, s: &TickSample) {
        self.ticks += 1;
        let wake_ns = s.wake_latency_ns();
        self.wake.record(wake_ns);
        self.exec.record(s.exec_ns());
        self.turnaround.record(s.turnaround_ns());
        self.last_wake_ns = wake_ns;
        self.last_release_ns = s.release_ns;

        let bucket = (wake_ns / 1000) as usize;
        match self.cyclic.get_mut(bucket) {
            Some(c) => *c += 1,
            None => {
                self.cyclic_overflows += 1;
                if self.cyclic_overflow_ticks.len() < self.cyclic_overflow_ticks.capacity() {
                    self.cyclic_overflow_ticks.push(s.tick);
                }
            }
        }

        if s.missed() {
            self.misses += 1;
            if self.miss_ticks.len() < MISS_TICKS_KEPT {
                self.miss_ticks.push(s.tick);
            }
            self.current_miss_run += 1;
            self.max_miss_run = self.max_miss_run.max(self.current_miss_run);
            if self.current_miss_run == self.long_run_threshold {
                self.long_miss_runs += 1;
            }
        } else {
            self.current_miss_run = 0;
        }

        self.max_lag_ns = self.max_lag_ns.max(wake_ns);
        if s.waited {
            self.end_catch_up(s.tick, s.release_ns);
        } else {
            self.catch_up.behind_ticks += 1;
            if self.behind_since.is_none() {
                self.behind_since = Some((s.tick, s.release_ns));
                self.catch_up.episodes += 1;
            }
        }
        self.series.record(s);
    }

    fn end_catch_up(&mut self, tick: u64, release_ns: u64) {
        if let Some((t0, r0)) = self.behind_since.take() {
            let ticks = tick - t0;
            let ns = release_ns.saturating_sub(r0);
            self.catch_up.longest_ticks = self.catch_up.longest_ticks.max(ticks);
            self.longest_behind_ns = self.longest_behind_ns.max(ns);
        }
    }

    pub fn ticks(&self) -> u64 {
        self.ticks
    }
    pub fn deadline_misses(&self) -> u64 {
        self.misses
    }
    pub fn current_miss_run(&self) -> u64 {
        self.current_miss_run
    }
    pub fn max_miss_run(&self) -> u64 {
        self.max_miss_run
    }
    pub fn long_miss_runs(&self) -> u64 {
        self.long_miss_runs
    }
    pub fn max_lag_ns(&self) -> u64 {
        self.max_lag_ns
    }
    pub fn behind(&self) -> bool {
        self.behind_since.is_some()
    }
    pub fn miss_ticks(&self) -> &[u64] {
        &self.miss_ticks
    }

    pub fn wake_latency(&self) -> Summary {
        self.wake.summary()
    }
    pub fn exec(&self) -> Summary {
        self.exec.summary()
    }
    pub fn turnaround(&self) -> Summary {
        self.turnaround.summary()
    }
    pub fn wake_latency_bins(&self) -> Vec<HistBin> {
        self.wake.log_bins()
    }
    pub fn exec_bins(&self) -> Vec<HistBin> {
        self.exec.log_bins()
    }
    pub fn series(&self, period_s: f64) -> Vec<LatencyPoint> {
        self.series.points(period_s)
    }

    /// Catch-up figures; a stretch still open at the end counts up to the last tick.
    pub fn catch_up(&self) -> CatchUp {
        let mut c = self.catch_up;
        let mut longest_ns = self.longest_behind_ns;
        if let Some((t0, r0)) = self.behind_since {
            c.longest_ticks = c.longest_ticks.max(self.ticks.saturating_sub(t0));
            longest_ns = longest_ns.max(self.last_release_ns.saturating_sub(r0));
        }
        c.longest_us = longest_ns as f64 / 1e3;
        c
    }

    pub fn cyclic_histogram(&self) -> CyclicHistogram {
        let n = self.wake.hist.len().max(1);
        let us = |ns: u64| ns / 1000;
        CyclicHistogram {
            counts: self.cyclic.clone(),
            overflows: self.cyclic_overflows,
            overflow_ticks: self.cyclic_overflow_ticks.clone(),
            min_us: if self.ticks == 0 {
                0
            } else {
                us(self.wake.min_ns)
            },
            act_us: us(self.last_wake_ns),
            // cyclictest sums integer-us samples; the mean of ns then truncated is as close.
            avg_us: (self.wake.sum_ns / u128::from(n) / 1000) as u64,
            max_us: us(self.wake.max_ns),
        }
    }
}

#[cfg(test)]
mod tests;
