//! Actual transmit periods against nominal ones (mean, jitter, max).

use serde::Serialize;

/// Running statistics of the intervals between successive events, in ns (Welford).
#[derive(Clone, Copy, Debug, Default)]
pub struct PeriodStats {
    last_ns: Option<u64>,
    count: u64,
    mean: f64,
    m2: f64,
    min_ns: u64,
    max_ns: u64,
    max_abs_dev_ns: f64,
    nominal_ns: f64,
}

impl PeriodStats {
    /// Statistics against a nominal period (0 if none).
    pub fn new(nominal_ns: u64) -> Self {
        Self {
            nominal_ns: nominal_ns as f64,
            ..Self::default()
        }
    }

    /// One event at `t_ns` (monotonic).
    pub fn record(&mut self, t_ns: u64) {
        if let Some(last) = self.last_ns {
            let dt = t_ns.saturating_sub(last);
            self.count += 1;
            let x = dt as f64;
            let delta = x - self.mean;
            self.mean += delta / self.count as f64;
            self.m2 += delta * (x - self.mean);
            self.min_ns = if self.count == 1 {
                dt
            } else {
                self.min_ns.min(dt)
            };
            self.max_ns = self.max_ns.max(dt);
            self.max_abs_dev_ns = self.max_abs_dev_ns.max((x - self.nominal_ns).abs());
        }
        self.last_ns = Some(t_ns);
    }

    /// Intervals measured (events − 1).
    pub fn intervals(&self) -> u64 {
        self.count
    }

    /// Mean interval, ns.
    pub fn mean_ns(&self) -> f64 {
        self.mean
    }

    /// Standard deviation of the interval, ns.
    pub fn jitter_ns(&self) -> f64 {
        if self.count < 2 {
            0.0
        } else {
            (self.m2 / (self.count - 1) as f64).sqrt()
        }
    }

    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    pub fn min_ns(&self) -> u64 {
        self.min_ns
    }

    /// Largest |interval − nominal|, ns.
    pub fn max_abs_deviation_ns(&self) -> f64 {
        self.max_abs_dev_ns
    }

    /// A report line for message `name`.
    pub fn report(&self, name: &str, id: u32, nominal_ms: f64) -> PeriodReport {
        PeriodReport {
            message: name.to_string(),
            id,
            nominal_ms,
            intervals: self.count,
            mean_ms: self.mean / 1e6,
            jitter_ms: self.jitter_ns() / 1e6,
            min_ms: self.min_ns as f64 / 1e6,
            max_ms: self.max_ns as f64 / 1e6,
            max_abs_deviation_ms: self.max_abs_dev_ns / 1e6,
        }
    }
}

/// Actual period of one periodic message, for the run report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PeriodReport {
    pub message: String,
    pub id: u32,
    pub nominal_ms: f64,
    pub intervals: u64,
    pub mean_ms: f64,
    /// Standard deviation of the period.
    pub jitter_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    /// Largest deviation of one period from the nominal one.
    pub max_abs_deviation_ms: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_known_intervals() {
        let mut s = PeriodStats::new(2_000_000);
        for t in [0, 2_000_000, 4_100_000, 5_900_000, 8_000_000] {
            s.record(t);
        }
        // Intervals 2.0, 2.1, 1.8, 2.1 ms.
        assert_eq!(s.intervals(), 4);
        assert!((s.mean_ns() - 2_000_000.0).abs() < 1e-6);
        let var = (0.0f64 + 0.01 + 0.04 + 0.01) / 3.0; // ms²
        assert!((s.jitter_ns() / 1e6 - var.sqrt()).abs() < 1e-9);
        assert_eq!((s.min_ns(), s.max_ns()), (1_800_000, 2_100_000));
        assert!((s.max_abs_deviation_ns() - 200_000.0).abs() < 1e-6);
        let r = s.report("M", 1, 2.0);
        assert!((r.max_ms - 2.1).abs() < 1e-12);
    }
}
