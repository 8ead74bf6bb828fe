//! Shift quality as a passenger feels it, from the plant's vehicle acceleration: peak jerk,
//! acceleration dip, shuffle amplitude and decay after the event, vibration dose value
//! (ISO 2631-1, Wd), and the oncoming clutch's slip time. The filters run over the whole run
//! (no start transient at an event); each shift or launch opens a [`QualityWatch`].

use super::filter::Cascade;
use dct_scenario::{QualitySettings, ShiftQuality};

/// The vehicle acceleration through the run's filters, one tick at a time.
#[derive(Debug, Clone)]
pub struct VehicleFilters {
    lowpass: Cascade,
    wd: Cascade,
    shuffle: Cascade,
    last_lowpassed: Option<f64>,
    dt_s: f64,
}

/// One tick of the filtered vehicle acceleration.
#[derive(Debug, Clone, Copy, Default)]
pub struct VehicleTick {
    /// Low-passed acceleration (m/s^2) and its derivative (m/s^3).
    pub acceleration_m_s2: f64,
    pub jerk_m_s3: f64,
    /// ISO 2631-1 Wd-weighted acceleration (m/s^2).
    pub weighted_m_s2: f64,
    /// Acceleration in the shuffle band (m/s^2).
    pub shuffle_m_s2: f64,
}

impl VehicleFilters {
    pub fn new(q: &QualitySettings, dt_s: f64) -> VehicleFilters {
        VehicleFilters {
            lowpass: Cascade(vec![super::filter::Biquad::lowpass(
                q.acceleration_lowpass_hz,
                dt_s,
            )]),
            wd: Cascade::iso2631_wd(dt_s),
            shuffle: Cascade::band_pass(q.shuffle_band_hz, dt_s),
            last_lowpassed: None,
            dt_s,
        }
    }

    pub fn step(&mut self, acceleration_m_s2: f64) -> VehicleTick {
        // The low-pass starts settled on the first value: no jerk from switching it on.
        if self.last_lowpassed.is_none() {
            for _ in 0..((1.0 / self.dt_s) as usize) {
                self.lowpass.step(acceleration_m_s2);
            }
        }
        let a = self.lowpass.step(acceleration_m_s2);
        let jerk = self.last_lowpassed.map_or(0.0, |p| (a - p) / self.dt_s);
        self.last_lowpassed = Some(a);
        VehicleTick {
            acceleration_m_s2: a,
            jerk_m_s3: jerk,
            weighted_m_s2: self.wd.step(acceleration_m_s2),
            shuffle_m_s2: self.shuffle.step(acceleration_m_s2),
        }
    }
}

/// Shuffle samples are kept one per this many seconds (1 kHz: 50 per period at 20 Hz).
const SHUFFLE_SAMPLE_S: f64 = 1e-3;

/// One shift or launch under watch: from its start, through its end, to the end of the
/// shuffle window after it.
#[derive(Debug, Clone)]
pub struct QualityWatch {
    q: ShiftQuality,
    dip_reference: bool,
    acceleration_min_m_s2: f64,
    fourth_power_sum: f64,
    /// Set when the event ended: the shuffle is watched from then on.
    ended_at_s: Option<f64>,
    shuffle: Vec<f64>,
    shuffle_every: u64,
    ticks_after: u64,
    window_s: f64,
    dt_s: f64,
}

impl QualityWatch {
    /// Opens at `t_s`; `v` is the tick the event starts on; `launch`: no dip (from rest).
    pub fn open(t_s: f64, v: &VehicleTick, q: &QualitySettings, dt_s: f64, launch: bool) -> Self {
        QualityWatch {
            q: ShiftQuality {
                acceleration_before_m_s2: v.acceleration_m_s2,
                watched_to_s: t_s,
                ..ShiftQuality::default()
            },
            dip_reference: !launch && v.acceleration_m_s2 >= q.dip_min_reference_m_s2,
            acceleration_min_m_s2: v.acceleration_m_s2,
            fourth_power_sum: 0.0,
            ended_at_s: None,
            shuffle: Vec::new(),
            shuffle_every: ((SHUFFLE_SAMPLE_S / dt_s).round() as u64).max(1),
            ticks_after: 0,
            window_s: q.shuffle_window_s,
            dt_s,
        }
    }

    /// One tick at `t_s`; `oncoming_slipping`: the oncoming clutch slips under clamp force.
    pub fn tick(&mut self, t_s: f64, v: &VehicleTick, oncoming_slipping: bool) {
        self.q.peak_jerk_m_s3 = self.q.peak_jerk_m_s3.max(v.jerk_m_s3.abs());
        self.fourth_power_sum += v.weighted_m_s2.powi(4) * self.dt_s;
        self.q.watched_to_s = t_s + self.dt_s;
        match self.ended_at_s {
            None => {
                self.acceleration_min_m_s2 = self.acceleration_min_m_s2.min(v.acceleration_m_s2);
                if oncoming_slipping {
                    self.q.slip_time_s += self.dt_s;
                }
            }
            Some(_) => {
                if self.ticks_after.is_multiple_of(self.shuffle_every) {
                    self.shuffle.push(v.shuffle_m_s2);
                }
                self.ticks_after += 1;
            }
        }
    }

    /// The event itself ended at `t_s`: the shuffle watch begins.
    pub fn end_event(&mut self, t_s: f64) {
        self.ended_at_s.get_or_insert(t_s);
    }

    /// True once the shuffle window after the event is over.
    pub fn watched_enough(&self) -> bool {
        self.ended_at_s.is_some()
            && self.ticks_after as f64 * self.dt_s >= self.window_s - 0.5 * self.dt_s
    }

    /// The figures (the watch may have been cut short by the next event or the run's end).
    pub fn finish(mut self) -> ShiftQuality {
        let before = self.q.acceleration_before_m_s2;
        self.q.acceleration_dip_pct = self
            .dip_reference
            .then(|| 100.0 * (before - self.acceleration_min_m_s2).max(0.0) / before);
        self.q.vdv_m_s1_75 = self.fourth_power_sum.powf(0.25);
        self.q.shuffle_amplitude_m_s2 = self.shuffle.iter().fold(0.0, |m, v| m.max(v.abs()));
        let dt = self.dt_s * self.shuffle_every as f64;
        self.q.shuffle_decay_s = decay_time_s(&self.shuffle, dt);
        self.q
    }
}

/// 1/e decay time (s) of an oscillation sampled every `dt_s`: the peaks of |x| from the
/// largest on, down to 5 % of it, fitted with ln|peak| = c − t/τ (least squares). `None`:
/// fewer than three such peaks, or an envelope that does not fall.
pub fn decay_time_s(x: &[f64], dt_s: f64) -> Option<f64> {
    let peaks: Vec<(f64, f64)> = (1..x.len().saturating_sub(1))
        .filter(|&i| {
            let m = x[i].abs();
            m > 0.0 && m >= x[i - 1].abs() && m > x[i + 1].abs()
        })
        .map(|i| (i as f64 * dt_s, x[i].abs()))
        .collect();
    let start = peaks
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))?
        .0;
    let floor = 0.05 * peaks[start].1;
    let fit: Vec<(f64, f64)> = peaks[start..]
        .iter()
        .take_while(|p| p.1 >= floor)
        .map(|&(t, m)| (t, m.ln()))
        .collect();
    if fit.len() < 3 {
        return None;
    }
    let n = fit.len() as f64;
    let (st, sy) = fit.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mt, my) = (st / n, sy / n);
    let (sxy, sxx) = fit.iter().fold((0.0, 0.0), |(a, b), p| {
        (a + (p.0 - mt) * (p.1 - my), b + (p.0 - mt) * (p.0 - mt))
    });
    let slope = sxy / sxx;
    (slope < 0.0).then(|| -1.0 / slope)
}

#[cfg(test)]
#[path = "vehicle_tests.rs"]
mod tests;
