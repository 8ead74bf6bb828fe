//! The time plots' data in bounded memory: each plotted signal reduced, as the ticks come, to
//! its minimum and maximum over short buckets of ticks (at most [`PLOT_POINTS`] points per
//! signal whatever the run's length). The plots draw one pixel column from the smallest and
//! largest value in it; with several buckets per pixel column (a plot is ~1400 px wide) the
//! picture is that of the full-rate series: no impact and no spike is lost.

/// Points per plotted signal at most: two per bucket (the bucket's extremes in time order),
/// or every tick when the run has no more ticks than this.
pub const PLOT_POINTS: usize = 8192;

/// Running min/max of `N` signals over buckets of ticks, on one shared time axis.
#[derive(Debug, Clone)]
pub struct Envelope<const N: usize> {
    /// Ticks per bucket; 1 keeps every tick.
    width: u64,
    in_bucket: u64,
    t_first_s: f64,
    t_last_s: f64,
    /// Per signal: (min, tick of min, max, tick of max) in the open bucket.
    open: [(f64, u64, f64, u64); N],
    t_s: Vec<f64>,
    columns: [Vec<f64>; N],
}

impl<const N: usize> Envelope<N> {
    /// For a run of `ticks` ticks (more are taken, in buckets of the same width).
    pub fn new(ticks: u64) -> Envelope<N> {
        let width = if ticks <= PLOT_POINTS as u64 {
            1
        } else {
            ticks.div_ceil(PLOT_POINTS as u64 / 2)
        };
        Envelope {
            width,
            in_bucket: 0,
            t_first_s: 0.0,
            t_last_s: 0.0,
            open: [(f64::NAN, 0, f64::NAN, 0); N],
            t_s: Vec::with_capacity(PLOT_POINTS + 2),
            columns: std::array::from_fn(|_| Vec::with_capacity(PLOT_POINTS + 2)),
        }
    }

    /// One tick at `t_s` with the signals' values.
    pub fn push(&mut self, t_s: f64, values: &[f64; N]) {
        if self.width == 1 {
            self.t_s.push(t_s);
            for (c, v) in self.columns.iter_mut().zip(values) {
                c.push(*v);
            }
            return;
        }
        let k = self.in_bucket;
        if k == 0 {
            self.t_first_s = t_s;
            self.open = values.map(|v| (v, 0, v, 0));
        } else {
            for (o, &v) in self.open.iter_mut().zip(values) {
                // NaN never wins a comparison: a bucket that starts NaN takes the next value.
                if v < o.0 || o.0.is_nan() {
                    (o.0, o.1) = (v, k);
                }
                if v > o.2 || o.2.is_nan() {
                    (o.2, o.3) = (v, k);
                }
            }
        }
        self.t_last_s = t_s;
        self.in_bucket += 1;
        if self.in_bucket == self.width {
            self.close();
        }
    }

    /// Emits the open bucket as two points: its extremes in the order they came, at its
    /// first tick and half way through it.
    fn close(&mut self) {
        if self.in_bucket == 0 {
            return;
        }
        let mid = 0.5 * (self.t_first_s + self.t_last_s);
        self.t_s.push(self.t_first_s);
        self.t_s.push(mid);
        for (c, (lo, at_lo, hi, at_hi)) in self.columns.iter_mut().zip(self.open) {
            let (a, b) = if at_lo <= at_hi { (lo, hi) } else { (hi, lo) };
            c.push(a);
            c.push(b);
        }
        self.in_bucket = 0;
    }

    /// The time axis and one column per signal.
    pub fn finish(mut self) -> (Vec<f64>, [Vec<f64>; N]) {
        self.close();
        (self.t_s, self.columns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_runs_keep_every_tick() {
        let mut e = Envelope::<2>::new(100);
        for k in 0..100 {
            e.push(k as f64, &[k as f64, -(k as f64)]);
        }
        let (t, [a, b]) = e.finish();
        assert_eq!(t.len(), 100);
        assert_eq!((a[37], b[37]), (37.0, -37.0));
    }

    #[test]
    fn long_runs_keep_every_extreme_in_bounded_points() {
        let ticks = 18_000_000u64 / 100; // scaled down; the bound is what matters
        let mut e = Envelope::<1>::new(ticks);
        for k in 0..ticks {
            // A quiet signal with one single-tick spike up and one down.
            let v = match k {
                123_457 => 9.0,
                54_321 => -4.0,
                _ => (k as f64 * 1e-3).sin(),
            };
            e.push(k as f64 * 1e-4, &[v]);
        }
        let (t, [c]) = e.finish();
        assert!(t.len() <= PLOT_POINTS + 2, "{} points", t.len());
        assert!(t.windows(2).all(|w| w[0] <= w[1]), "time stays ordered");
        let max = c.iter().copied().fold(f64::MIN, f64::max);
        let min = c.iter().copied().fold(f64::MAX, f64::min);
        assert_eq!((max, min), (9.0, -4.0), "the spikes survive");
        let at = t[c.iter().position(|&v| v == 9.0).expect("spike")];
        assert!((at - 12.3457).abs() < 0.03, "spike near its time: {at}");
    }
}
