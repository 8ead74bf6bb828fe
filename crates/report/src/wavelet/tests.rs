use super::*;

const FS_HZ: f64 = 10_000.0;

fn sine(freq_hz: f64, amplitude: f64, duration_s: f64) -> Vec<f64> {
    let n = (duration_s * FS_HZ) as usize;
    (0..n)
        .map(|i| amplitude * (2.0 * PI * freq_hz * i as f64 / FS_HZ).sin())
        .collect()
}

fn magnitude_near(s: &Scalogram, t_s: f64, f_hz: f64) -> f64 {
    let ti = s.time_index(t_s).expect("time inside");
    let fi = s
        .freqs_hz()
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - f_hz).abs().total_cmp(&(b.1 - f_hz).abs()))
        .map(|(i, _)| i)
        .expect("frequencies");
    s.magnitude(fi, ti).expect("in range")
}

#[test]
fn unit_sine_reads_one_at_its_frequency_whatever_the_frequency() {
    for f in [30.0, 160.0, 700.0, 2500.0] {
        // The analysed frequency is exactly the sine's: the normalisation is checked
        // on its own, apart from grid spacing.
        let freqs = [f / 1.5, f, f * 1.5];
        let s = morlet_scalogram(&sine(f, 1.0, 2.0), FS_HZ, &freqs, 6.0).expect("ok");
        let m = magnitude_near(&s, 1.0, f);
        assert!((m - 1.0).abs() < 0.05, "f = {f} Hz: |W| = {m}");
    }
}

#[test]
fn magnitude_scales_with_amplitude() {
    let freqs = log_spaced_hz(100.0, 400.0, 30);
    let s = morlet_scalogram(&sine(200.0, 3.5, 1.0), FS_HZ, &freqs, 6.0).expect("ok");
    let ti = s.time_index(0.5).expect("inside");
    let peak = (0..s.n_freqs())
        .map(|fi| s.magnitude(fi, ti).expect("in range"))
        .fold(0.0, f64::max);
    assert!((peak - 3.5).abs() < 0.35, "peak {peak}");
}

#[test]
fn ridge_finds_a_sine_within_two_percent() {
    let freqs = log_spaced_hz(50.0, 1000.0, 60);
    for f in [73.0, 160.0, 455.0] {
        let s = morlet_scalogram(&sine(f, 1e-5, 2.0), FS_HZ, &freqs, 6.0).expect("ok");
        let ridge = s
            .ridge_hz(s.time_index(1.0).expect("inside"))
            .expect("ridge");
        assert!(
            (ridge / f - 1.0).abs() < 0.02,
            "sine {f} Hz: ridge {ridge} Hz"
        );
        let over = s.ridge_over(0.5..1.5).expect("ridge");
        assert!(
            (over / f - 1.0).abs() < 0.02,
            "sine {f} Hz: ridge_over {over} Hz"
        );
    }
}

#[test]
fn ridge_follows_a_linear_chirp() {
    // 100 Hz -> 400 Hz in 4 s: instantaneous frequency f0 + k t.
    let (f0, k, dur) = (100.0, 75.0, 4.0);
    let n = (dur * FS_HZ) as usize;
    let signal: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / FS_HZ;
            (2.0 * PI * (f0 * t + 0.5 * k * t * t)).sin()
        })
        .collect();
    let freqs = log_spaced_hz(50.0, 800.0, 80);
    let s = morlet_scalogram(&signal, FS_HZ, &freqs, 8.0).expect("ok");
    for t in [0.5, 1.5, 2.5, 3.5] {
        let ridge = s.ridge_hz(s.time_index(t).expect("inside")).expect("ridge");
        let expected = f0 + k * t;
        assert!(
            (ridge / expected - 1.0).abs() < 0.04,
            "t = {t} s: ridge {ridge} Hz, chirp at {expected} Hz"
        );
    }
}

#[test]
fn two_tones_in_sequence_are_told_apart() {
    let mut signal = sine(120.0, 1.0, 1.0);
    signal.extend(sine(480.0, 1.0, 1.0));
    let freqs = log_spaced_hz(60.0, 1000.0, 50);
    let s = morlet_scalogram(&signal, FS_HZ, &freqs, 6.0).expect("ok");
    let first = s.ridge_over(0.2..0.8).expect("ridge");
    let second = s.ridge_over(1.2..1.8).expect("ridge");
    assert!((first / 120.0 - 1.0).abs() < 0.03, "first {first}");
    assert!((second / 480.0 - 1.0).abs() < 0.03, "second {second}");
}

#[test]
fn long_signal_is_decimated_in_time() {
    // 10 s at 10 kHz analysed up to 500 Hz: about (1 + 6/6)·500 = 1 kHz output rate.
    let signal = sine(160.0, 1.0, 10.0);
    let freqs = log_spaced_hz(40.0, 500.0, 40);
    let s = morlet_scalogram(&signal, FS_HZ, &freqs, 6.0).expect("ok");
    assert!(
        s.n_times() < signal.len() / 8,
        "{} output times for {} samples",
        s.n_times(),
        signal.len()
    );
    let span = s.t_s()[s.n_times() - 1] - s.t_s()[0];
    assert!((span - 10.0).abs() < 0.01, "time span {span} s");
    let ridge = s.ridge_over(2.0..8.0).expect("ridge");
    assert!((ridge / 160.0 - 1.0).abs() < 0.02, "ridge {ridge}");
}

#[test]
fn output_rate_pools_to_the_requested_grid_and_keeps_impacts() {
    // A lone 1 ms burst at 5 s, in silence.
    let mut signal = vec![0.0; 100_000];
    for (i, x) in signal.iter_mut().enumerate().skip(50_000).take(10) {
        *x = (2.0 * PI * 1000.0 * i as f64 / FS_HZ).sin();
    }
    let freqs = log_spaced_hz(200.0, 2000.0, 20);
    let exact = morlet_scalogram(&signal, FS_HZ, &freqs, 6.0).expect("ok");
    let options = MorletOptions {
        output_rate_hz: Some(50.0),
        t_start_s: 2.0,
        ..MorletOptions::default()
    };
    let pooled = morlet_scalogram_with(&signal, FS_HZ, &freqs, &options).expect("ok");
    assert!(
        (pooled.n_times() as f64 - 500.0).abs() <= 2.0,
        "{}",
        pooled.n_times()
    );
    assert!((pooled.t_s()[0] - 2.0).abs() < 1e-12);
    let rel = pooled.max_magnitude() / exact.max_magnitude();
    assert!(
        (rel - 1.0).abs() < 1e-9,
        "pooling lost the peak: ratio {rel}"
    );
}

#[test]
fn constant_signal_has_no_ridge_and_does_not_panic() {
    let s = morlet_scalogram(&[4.2; 5000], FS_HZ, &[100.0, 200.0], 6.0).expect("ok");
    assert!(s.max_magnitude() < 1e-9);
    assert_eq!(s.ridge_hz(0), None);
    assert_eq!(s.ridge_over(0.0..0.5), None);
    assert_eq!(s.ridge_hz(s.n_times()), None);
}

#[test]
fn bad_input_is_a_clean_error() {
    let ok = sine(100.0, 1.0, 0.1);
    assert_eq!(
        morlet_scalogram(&[], FS_HZ, &[100.0], 6.0),
        Err(WaveletError::SignalTooShort(0))
    );
    let mut nan = ok.clone();
    nan[7] = f64::NAN;
    assert!(matches!(
        morlet_scalogram(&nan, FS_HZ, &[100.0], 6.0),
        Err(WaveletError::NonFiniteSample { index: 7, .. })
    ));
    assert_eq!(
        morlet_scalogram(&ok, 0.0, &[100.0], 6.0),
        Err(WaveletError::BadSampleRate(0.0))
    );
    assert_eq!(
        morlet_scalogram(&ok, FS_HZ, &[], 6.0),
        Err(WaveletError::NoFrequencies)
    );
    assert!(matches!(
        morlet_scalogram(&ok, FS_HZ, &[100.0, 6000.0], 6.0),
        Err(WaveletError::BadFrequency { index: 1, .. })
    ));
    assert!(matches!(
        morlet_scalogram(&ok, FS_HZ, &[200.0, 100.0], 6.0),
        Err(WaveletError::BadFrequency { index: 1, .. })
    ));
    assert!(matches!(
        morlet_scalogram(&ok, FS_HZ, &[100.0], f64::NAN),
        Err(WaveletError::BadOmega0(_))
    ));
    let bad_rate = MorletOptions {
        output_rate_hz: Some(-1.0),
        ..MorletOptions::default()
    };
    assert!(matches!(
        morlet_scalogram_with(&ok, FS_HZ, &[100.0], &bad_rate),
        Err(WaveletError::BadOutputRate(_))
    ));
}

#[test]
fn mesh_frequency_is_shaft_speed_times_teeth() {
    // The paper's example: 500 rpm x 19 teeth = 158.3 Hz.
    let t: Vec<f64> = (0..10_000).map(|i| i as f64 * 1e-4).collect();
    let w = vec![500.0 * 2.0 * PI / 60.0; t.len()];
    let line = mesh_frequency_line(&t, &w, 19, 100);
    assert_eq!(line.len(), 100);
    assert!((line[0].1 - 158.333).abs() < 0.01, "{:?}", line[0]);
    assert!(line.windows(2).all(|p| p[0].0 < p[1].0));
    assert!(mesh_frequency_line(&t, &[], 19, 100).is_empty());
    assert!(mesh_frequency_line(&t[..1], &[f64::NAN], 19, 100)[0]
        .1
        .is_nan());
}

#[test]
fn log_spacing_is_geometric_and_rejects_nonsense() {
    let f = log_spaced_hz(10.0, 1000.0, 3);
    assert_eq!(f.len(), 3);
    assert!((f[1] - 100.0).abs() < 1e-9);
    assert!(log_spaced_hz(0.0, 10.0, 5).is_empty());
    assert!(log_spaced_hz(10.0, 5.0, 5).is_empty());
}

#[test]
fn smooth_sizes_are_the_next_2_3_5_smooth_number() {
    let is_smooth = |mut r: usize| {
        for p in [2, 3, 5] {
            while r.is_multiple_of(p) {
                r /= p;
            }
        }
        r == 1
    };
    for n in [1, 7, 97, 1001, 100_001] {
        let m = next_smooth(n);
        assert!(m >= n && is_smooth(m), "{n} -> {m}");
        assert!(
            (n..m).all(|k| !is_smooth(k)),
            "{n} -> {m} skipped a smooth size"
        );
    }
}
