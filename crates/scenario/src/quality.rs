//! `[quality]`: how a run measures shift quality and shaft-speed oscillation (bands, filters,
//! windows), and the figures it gives per shift and per launch. Every key is optional; the
//! defaults are the ones docs/scenarios.md ("Shift quality") explains.

use serde::{Deserialize, Serialize};

/// The measurement settings of `[quality]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QualitySettings {
    /// Band of the input-shaft speed oscillation (Hz, low and high edge of a 2nd-order
    /// Butterworth band-pass run forward and backward). 20 Hz: below the 1st torsional mode
    /// in 1st gear (33 Hz on the paper preset), above what a synchronisation ramp of 50 ms or
    /// more puts in; 250 Hz: above the 2nd engine order at 6000 rpm (200 Hz), far below the
    /// second torsional mode (1.3 kHz and up).
    pub oscillation_band_hz: [f64; 2],
    /// Low-pass (Hz, 2nd-order Butterworth) on the vehicle acceleration before it is
    /// differentiated into jerk and its dip is read: the 10-30 Hz of shift-quality practice,
    /// above the shuffle, below the tick-to-tick contact chatter.
    pub acceleration_lowpass_hz: f64,
    /// Band (Hz) of the shuffle (the vehicle's 1st mode, 2-10 Hz on the vehicle preset).
    pub shuffle_band_hz: [f64; 2],
    /// How long after a shift (or launch) ends the shuffle is watched (s); cut short by the
    /// next shift or the end of the run.
    pub shuffle_window_s: f64,
    /// An acceleration dip is given only where the acceleration before the shift was at
    /// least this (m/s^2): a dip of a coasting vehicle's near-zero acceleration means nothing.
    pub dip_min_reference_m_s2: f64,
}

impl Default for QualitySettings {
    fn default() -> QualitySettings {
        QualitySettings {
            oscillation_band_hz: [20.0, 250.0],
            acceleration_lowpass_hz: 30.0,
            shuffle_band_hz: [1.0, 20.0],
            shuffle_window_s: 1.5,
            dip_min_reference_m_s2: 0.2,
        }
    }
}

impl QualitySettings {
    /// Checks the bands against each other and against the tick rate: `Err((key, why))`.
    pub fn validate(&self, rate_hz: f64) -> Result<(), (String, String)> {
        let nyquist = rate_hz / 2.0;
        let band = |key: &str, b: [f64; 2]| {
            if b[0] > 0.0 && b[0] < b[1] && b[1] < nyquist {
                Ok(())
            } else {
                Err((
                    format!("quality.{key}"),
                    format!(
                        "[{}, {}] Hz: need 0 < low < high < half the tick rate ({nyquist} Hz)",
                        b[0], b[1]
                    ),
                ))
            }
        };
        band("oscillation_band_hz", self.oscillation_band_hz)?;
        band("shuffle_band_hz", self.shuffle_band_hz)?;
        let lp = self.acceleration_lowpass_hz;
        if !(lp > 0.0 && lp < nyquist) {
            return Err((
                "quality.acceleration_lowpass_hz".into(),
                format!("{lp} Hz: need 0 < f < {nyquist} Hz"),
            ));
        }
        if !(self.shuffle_window_s >= 0.0 && self.shuffle_window_s.is_finite()) {
            return Err((
                "quality.shuffle_window_s".into(),
                "must be a finite number >= 0".into(),
            ));
        }
        if self.dip_min_reference_m_s2.is_nan() || self.dip_min_reference_m_s2 <= 0.0 {
            return Err((
                "quality.dip_min_reference_m_s2".into(),
                "must be > 0".into(),
            ));
        }
        Ok(())
    }
}

/// What a passenger feels of one shift or launch: from its start to the end of the shuffle
/// watch after it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ShiftQuality {
    /// Largest |jerk| of the low-passed vehicle acceleration (m/s^3).
    pub peak_jerk_m_s3: f64,
    /// Vehicle acceleration (low-passed) when the event began (m/s^2).
    pub acceleration_before_m_s2: f64,
    /// 100 (before − min) / before over the event; `None` where the acceleration before was
    /// below `dip_min_reference_m_s2` (and for launches, which start from rest).
    pub acceleration_dip_pct: Option<f64>,
    /// Largest |band-passed acceleration| in the shuffle band after the event (m/s^2).
    pub shuffle_amplitude_m_s2: f64,
    /// Time for the shuffle's envelope to fall to 1/e (s): from a straight-line fit to the log
    /// of its successive peaks. `None`: fewer than three peaks above the floor, or not
    /// decaying.
    pub shuffle_decay_s: Option<f64>,
    /// Vibration dose value of the longitudinal acceleration, ISO 2631-1 Wd weighting
    /// (m/s^1.75), from the event's start to the end of its shuffle watch.
    pub vdv_m_s1_75: f64,
    /// Time the oncoming clutch slipped under clamp force during the event (s).
    pub slip_time_s: f64,
    /// End of the shuffle watch (s): the figures above cover `t_start_s` to this.
    pub watched_to_s: f64,
}
