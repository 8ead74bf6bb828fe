//! Synthetic accelerations with known figures.
use super::*;
use std::f64::consts::PI;

const DT: f64 = 1e-4;

/// Runs `a(t)` for `t_end` s; the watch opens at `t_open` and the event ends at `t_event_end`.
fn watch(a: impl Fn(f64) -> f64, t_open: f64, t_event_end: f64, t_end: f64) -> ShiftQuality {
    let q = QualitySettings {
        shuffle_window_s: 100.0,
        ..QualitySettings::default()
    };
    let mut f = VehicleFilters::new(&q, DT);
    let mut w: Option<QualityWatch> = None;
    for k in 0..(t_end / DT).round() as u64 {
        let t = k as f64 * DT;
        let v = f.step(a(t));
        if w.is_none() && t >= t_open {
            w = Some(QualityWatch::open(t, &v, &q, DT, false));
        }
        if let Some(w) = w.as_mut() {
            if t >= t_event_end {
                w.end_event(t);
            }
            w.tick(t, &v, false);
        }
    }
    w.expect("the watch opened").finish()
}

#[test]
fn a_decaying_sine_gives_its_decay_time() {
    let (tau, f) = (0.3, 4.0);
    let x: Vec<f64> = (0..2000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            2.0 * (-t / tau).exp() * (2.0 * PI * f * t + 0.4).sin()
        })
        .collect();
    let got = decay_time_s(&x, 1e-3).expect("a decay");
    assert!((got / tau - 1.0).abs() < 0.02, "{got} against {tau}");
    let steady: Vec<f64> = (0..2000)
        .map(|k| (2.0 * PI * f * k as f64 * 1e-3).sin())
        .collect();
    assert_eq!(
        decay_time_s(&steady, 1e-3),
        None,
        "no decay in a steady sine"
    );
}

#[test]
fn shuffle_after_the_event_is_measured_through_the_band_pass() {
    // A 5 Hz shuffle decaying with tau 0.25 s on a 1.5 m/s^2 acceleration, after the event
    // ends at 1 s.
    let (tau, amp) = (0.25, 0.8);
    let q = watch(
        |t| {
            let s = if t >= 1.0 {
                amp * (-(t - 1.0) / tau).exp() * (2.0 * PI * 5.0 * (t - 1.0)).sin()
            } else {
                0.0
            };
            1.5 + s
        },
        0.5,
        1.0,
        3.0,
    );
    let decay = q.shuffle_decay_s.expect("a decay");
    assert!((decay / tau - 1.0).abs() < 0.15, "{decay} against {tau}");
    // The signal's own largest peak: where tan(w t) = w tau, 0.66 m/s^2 at 46 ms; the causal
    // band-pass meets the oscillation's onset with its own transient.
    let w = 2.0 * PI * 5.0;
    let t_peak = (w * tau).atan() / w;
    let peak = amp * (-t_peak / tau).exp() * (w * t_peak).sin();
    assert!(
        (q.shuffle_amplitude_m_s2 / peak - 1.0).abs() < 0.2,
        "{} against {peak}",
        q.shuffle_amplitude_m_s2
    );
}

#[test]
fn a_known_jerk_profile_gives_its_peak() {
    // jerk = J sin^2(pi t / T) for 0 <= t <= T, then 0: the acceleration rises by J T / 2.
    let (j, tp) = (12.0, 0.5);
    let a = |t: f64| {
        let t = t - 1.0;
        if t <= 0.0 {
            0.5
        } else if t <= tp {
            0.5 + j * (t / 2.0 - tp / (4.0 * PI) * (2.0 * PI * t / tp).sin())
        } else {
            0.5 + j * tp / 2.0
        }
    };
    let q = watch(a, 0.5, 2.0, 2.5);
    assert!(
        (q.peak_jerk_m_s3 / j - 1.0).abs() < 0.02,
        "{} against {j}",
        q.peak_jerk_m_s3
    );
    let dip = q.acceleration_dip_pct.expect("0.5 m/s^2 before");
    assert!(dip.abs() < 1e-9, "it only rose: {dip}");
}

#[test]
fn an_acceleration_dip_is_a_share_of_the_acceleration_before() {
    let q = watch(
        |t| if (1.0..1.3).contains(&t) { 0.5 } else { 2.0 },
        0.8,
        1.6,
        1.7,
    );
    let dip = q.acceleration_dip_pct.expect("2 m/s^2 before");
    // 75 %, and the low-pass's step undershoot (4.3 % of the 1.5 m/s^2 step for a 2nd-order
    // Butterworth): 78.2 %.
    let want = 100.0 * (2.0 - (0.5 - 0.0432 * 1.5)) / 2.0;
    assert!((dip - want).abs() < 0.3, "{dip} against {want}");
}

/// |Wd(f)| of ISO 2631-1 from its analog definition.
fn wd_analog(f: f64) -> f64 {
    let w = 2.0 * PI * f;
    let (w1, w2, w3, w4, q4) = (2.0 * PI * 0.4, 2.0 * PI * 100.0, 4.0 * PI, 4.0 * PI, 0.63);
    let hp = (w / w1).powi(2) / (1.0 + (w / w1).powi(4)).sqrt();
    let lp = 1.0 / (1.0 + (w / w2).powi(4)).sqrt();
    let num = (1.0 + (w / w3).powi(2)).sqrt();
    let den = ((1.0 - (w / w4).powi(2)).powi(2) + (w / (q4 * w4)).powi(2)).sqrt();
    hp * lp * num / den
}

#[test]
fn wd_matches_the_standard_s_table() {
    // ISO 2631-1:1997 Table 3, Wd x 1000: 1 Hz 1011, 4 Hz 512, 16 Hz 125.
    for (f, table) in [(1.0, 1.011), (4.0, 0.512), (16.0, 0.125)] {
        assert!((wd_analog(f) / table - 1.0).abs() < 0.01, "{f} Hz");
    }
}

#[test]
fn vdv_of_a_steady_sine_is_the_formula_times_wd() {
    // VDV of A sin(wt) over T: (3/8 A^4 T)^(1/4); weighted: x |Wd(f)|.
    let (amp, f, t0, t1) = (1.2, 4.0, 3.0, 13.0);
    let q = watch(|t| amp * (2.0 * PI * f * t).sin(), t0, t1, t1);
    let want = (3.0 / 8.0 * amp.powi(4) * (t1 - t0)).powf(0.25) * wd_analog(f);
    assert!(
        (q.vdv_m_s1_75 / want - 1.0).abs() < 0.01,
        "{} against {want}",
        q.vdv_m_s1_75
    );
}
