//! `[quality]`: how a run measures shift quality and shaft-speed oscillation (bands, filters,
//! windows), and the figures it gives per shift and per launch. The defaults are the file
//! `bench-configs/quality.toml` (built in); a scenario's `[quality]` overrides single keys of
//! it (docs/scenarios.md, "Shift quality").

use serde::{Deserialize, Serialize};

/// The shipped defaults, `bench-configs/quality.toml`.
pub const SHIPPED_QUALITY_TOML: &str = include_str!("../../../bench-configs/quality.toml");

/// The measurement settings of `[quality]` (what each key means: bench-configs/quality.toml).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QualitySettings {
    /// Band of the input-shaft speed oscillation (Hz, low and high edge of a 2nd-order
    /// Butterworth band-pass run forward and backward).
    pub oscillation_band_hz: [f64; 2],
    /// Low-pass (Hz, 2nd-order Butterworth) on the vehicle acceleration before jerk and dip.
    pub acceleration_lowpass_hz: f64,
    /// Band (Hz) of the shuffle (the vehicle's 1st mode).
    pub shuffle_band_hz: [f64; 2],
    /// How long after a shift (or launch) ends the shuffle is watched (s).
    pub shuffle_window_s: f64,
    /// An acceleration dip is given only where the acceleration before the shift was at
    /// least this (m/s^2).
    pub dip_min_reference_m_s2: f64,
}

impl Default for QualitySettings {
    /// The shipped defaults. The file is built in and checked by a unit test, so this cannot
    /// fail at run time.
    fn default() -> QualitySettings {
        QualitySettings::with_overrides(None).expect("bench-configs/quality.toml is valid")
    }
}

impl QualitySettings {
    /// The shipped defaults with the keys of a scenario's `[quality]` table put over them;
    /// `Err` names an unknown key or a value of the wrong type.
    pub fn with_overrides(overrides: Option<&toml::Table>) -> Result<QualitySettings, String> {
        let mut table: toml::Table = toml::from_str(SHIPPED_QUALITY_TOML)
            .map_err(|e| format!("bench-configs/quality.toml: {e}"))?;
        if let Some(o) = overrides {
            for (key, value) in o {
                table.insert(key.clone(), value.clone());
            }
        }
        QualitySettings::deserialize(toml::Value::Table(table)).map_err(|e| e.to_string())
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> toml::Table {
        toml::from_str(text).expect("test TOML")
    }

    #[test]
    fn the_shipped_defaults_parse_and_hold_at_10_khz() {
        let q = QualitySettings::with_overrides(None).expect("shipped file");
        q.validate(10_000.0).expect("valid at 10 kHz");
        assert_eq!(q, QualitySettings::default());
        // Every key is in the file: a struct field without one would fail to deserialise.
        let shipped = table(SHIPPED_QUALITY_TOML);
        assert_eq!(shipped.len(), 5, "{shipped:?}");
    }

    #[test]
    fn a_scenario_key_overrides_only_itself() {
        let base = QualitySettings::default();
        let q = QualitySettings::with_overrides(Some(&table("shuffle_window_s = 0.5")))
            .expect("override");
        assert_eq!(q.shuffle_window_s, 0.5);
        assert_ne!(base.shuffle_window_s, 0.5);
        assert_eq!(
            QualitySettings {
                shuffle_window_s: base.shuffle_window_s,
                ..q
            },
            base
        );
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_refused_by_name() {
        let e = QualitySettings::with_overrides(Some(&table("shuffle_windw_s = 1.0")))
            .expect_err("unknown key");
        assert!(e.contains("shuffle_windw_s"), "{e}");
        let e = QualitySettings::with_overrides(Some(&table("oscillation_band_hz = 20.0")))
            .expect_err("a number for a band");
        assert!(
            e.contains("oscillation_band_hz") || e.contains("array"),
            "{e}"
        );
    }
}
