//! What a speed-trace driver did: its tracking of the trace (streamed, bounded memory) and,
//! when the run records, the pedal and brake it applied at 10 Hz (`driver.csv`).

use dct_scenario::DriverSample;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// Rows of `driver.csv` per simulated second: enough to see every pedal move of a drive
/// cycle (1 Hz trace points), 18 000 rows for 1800 s.
const ROWS_PER_S: f64 = 10.0;

/// How well the driver followed the trace (summary.json `driver`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriverTracking {
    /// RMS of trace speed − vehicle speed over the run, km/h.
    pub rms_error_km_h: f64,
    /// Largest |trace − vehicle| speed, km/h, and when.
    pub max_error_km_h: f64,
    pub max_error_at_s: f64,
    /// The tolerance band (the trace's `tolerance_km_h`) and the time spent outside it, s.
    pub tolerance_km_h: f64,
    pub outside_tolerance_s: f64,
    /// Time with the brake applied, s; pedal and brake averaged over the run.
    pub braking_s: f64,
    pub mean_pedal: f64,
    pub mean_brake: f64,
}

/// One `driver.csv` row: t_s, target_km_h, vehicle_km_h, pedal, brake.
pub type DriverRow = [f64; 5];

/// Streams the tracking figures of a speed-trace run and optionally keeps decimated rows.
#[derive(Debug)]
pub struct DriverTrace {
    dt_s: f64,
    every_ticks: u64,
    record: bool,
    pub rows: Vec<DriverRow>,
    stats: DriverTracking,
    sq_sum: f64,
    pedal_sum: f64,
    brake_sum: f64,
    n: u64,
}

impl DriverTrace {
    pub fn new(dt_s: f64, tolerance_km_h: f64, record: bool) -> DriverTrace {
        DriverTrace {
            dt_s,
            every_ticks: ((1.0 / ROWS_PER_S / dt_s).round() as u64).max(1),
            record,
            rows: Vec::new(),
            stats: DriverTracking {
                tolerance_km_h,
                ..DriverTracking::default()
            },
            sq_sum: 0.0,
            pedal_sum: 0.0,
            brake_sum: 0.0,
            n: 0,
        }
    }

    /// Tick `k`: what the driver applied and the vehicle speed it saw; the `driver.csv` row
    /// when one is due (kept in `rows` too when recording).
    pub fn push(
        &mut self,
        k: u64,
        t_s: f64,
        d: &DriverSample,
        vehicle_km_h: f64,
    ) -> Option<DriverRow> {
        let target = d.target_km_h?;
        let e = target - vehicle_km_h;
        self.sq_sum += e * e;
        self.pedal_sum += d.pedal;
        self.brake_sum += d.brake;
        self.n += 1;
        let s = &mut self.stats;
        if e.abs() > s.max_error_km_h {
            s.max_error_km_h = e.abs();
            s.max_error_at_s = t_s;
        }
        if e.abs() > s.tolerance_km_h {
            s.outside_tolerance_s += self.dt_s;
        }
        if d.brake > 0.0 {
            s.braking_s += self.dt_s;
        }
        if !k.is_multiple_of(self.every_ticks) {
            return None;
        }
        let row = [t_s, target, vehicle_km_h, d.pedal, d.brake];
        if self.record {
            self.rows.push(row);
        }
        Some(row)
    }

    /// The tracking figures; `None` when the driver had no trace.
    pub fn tracking(&self) -> Option<DriverTracking> {
        (self.n > 0).then(|| {
            let n = self.n as f64;
            DriverTracking {
                rms_error_km_h: (self.sq_sum / n).sqrt(),
                mean_pedal: self.pedal_sum / n,
                mean_brake: self.brake_sum / n,
                ..self.stats
            }
        })
    }

    /// `driver.csv`: the kept rows (nothing written when there are none).
    pub fn write_csv(&self, path: &Path) -> std::io::Result<()> {
        if self.rows.is_empty() {
            return Ok(());
        }
        let mut w = create_csv(path)?;
        for row in &self.rows {
            write_row(&mut w, row)?;
        }
        w.flush()
    }
}

/// Creates `driver.csv` with its header.
pub fn create_csv(path: &Path) -> std::io::Result<std::io::BufWriter<std::fs::File>> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "t_s,target_km_h,vehicle_km_h,pedal,brake")?;
    Ok(w)
}

/// One `driver.csv` row.
pub fn write_row(w: &mut impl Write, row: &DriverRow) -> std::io::Result<()> {
    let [t, target, v, pedal, brake] = row;
    writeln!(w, "{t:.3},{target:.3},{v:.3},{pedal:.4},{brake:.4}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_figures_and_decimated_rows() {
        let mut tr = DriverTrace::new(1e-3, 2.0, true);
        for k in 0..1000u64 {
            let t = k as f64 * 1e-3;
            let d = DriverSample {
                pedal: 0.5,
                brake: if k >= 900 { 0.2 } else { 0.0 },
                target_km_h: Some(10.0),
                ..DriverSample::default()
            };
            // 3 km/h behind in the first 100 ms, on the trace after.
            tr.push(k, t, &d, if k < 100 { 7.0 } else { 10.0 });
        }
        let s = tr.tracking().expect("a trace");
        assert!((s.outside_tolerance_s - 0.1).abs() < 1e-9, "{s:?}");
        assert!((s.max_error_km_h - 3.0).abs() < 1e-12 && s.max_error_at_s == 0.0);
        assert!((s.rms_error_km_h - (0.1f64 * 9.0).sqrt()).abs() < 1e-9);
        assert!((s.braking_s - 0.1).abs() < 1e-9);
        assert_eq!(tr.rows.len(), 10, "10 rows per simulated second");
    }

    #[test]
    fn no_trace_no_figures() {
        let mut tr = DriverTrace::new(1e-4, 2.0, true);
        tr.push(0, 0.0, &DriverSample::default(), 0.0);
        assert!(tr.tracking().is_none() && tr.rows.is_empty());
    }
}
