//! Modes of the linearised driveline in each gear (natural frequency, damping ratio), for both
//! presets, and a free-decay fit of a simulated torque step that checks the first one.

use dct_model::driveline::{D, V};
use dct_model::*;

fn params(file: &str) -> DriveLineParams {
    let path = format!("{}/../../bench-configs/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let p: DriveLineParams = toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    p.validate().unwrap_or_else(|e| panic!("{path}: {e}"));
    p
}

fn plant(file: &str) -> DriveLine {
    DriveLine::new(&params(file), &InitialState::default())
}

fn describe(m: &dct_model::modal::Mode) -> String {
    format!(
        "{:.2} Hz zeta {:.4} ({})",
        m.frequency_hz,
        m.damping_ratio,
        m.dominant_bodies.join("+")
    )
}

#[test]
fn vehicle_preset_has_a_damped_shuffle_mode_in_the_first_four_gears() {
    let d = plant("dct_vehicle.toml");
    let mut shuffle_hz = Vec::new();
    for g in 1..=6 {
        let modes = d.modes_in_gear(g);
        let text: Vec<String> = modes.iter().take(3).map(describe).collect();
        eprintln!("vehicle preset, gear {g}: {}", text.join(", "));
        let first = &modes[0];
        assert!(
            first.dominant_bodies.iter().any(|b| b == "f"),
            "gear {g}: the first mode is the engine swinging against the vehicle: {text:?}"
        );
        if g <= 4 {
            // The run-up's gears: the shuffle of a passenger car, damped as tyres damp it.
            assert!(
                (2.0..=8.0).contains(&first.frequency_hz),
                "gear {g}: shuffle at {:.2} Hz",
                first.frequency_hz
            );
            assert!(
                (0.02..=0.1).contains(&first.damping_ratio),
                "gear {g}: shuffle damping ratio {:.4}",
                first.damping_ratio
            );
        }
        // The next mode (differential on the final drive) is damped too, not ringing for seconds.
        assert!(
            modes[1].damping_ratio > 0.02,
            "gear {g}: {}",
            describe(&modes[1])
        );
        shuffle_hz.push(first.frequency_hz);
    }
    // A shorter ratio reflects less engine inertia: the shuffle rises gear by gear.
    assert!(shuffle_hz.windows(2).all(|w| w[1] > w[0]), "{shuffle_hz:?}");
}

#[test]
fn paper_preset_first_mode_is_the_lightly_damped_one_the_rigid_vehicle_gives() {
    // Kept as the paper has it: D carries the vehicle rigidly, the shafts' dampers are sized on
    // their adjacent small inertias, and the first mode (engine against the vehicle through the
    // synchroniser spring) rings for seconds.
    let d = plant("dct_paper.toml");
    for g in 1..=6 {
        let modes = d.modes_in_gear(g);
        let text: Vec<String> = modes.iter().take(3).map(describe).collect();
        eprintln!("paper preset, gear {g}: {}", text.join(", "));
        assert!(modes[0].frequency_hz > 20.0 && modes[0].damping_ratio < 0.01);
    }
}

/// Peaks and troughs of a sampled signal (index, value), from a strict sign change of the slope.
fn extrema(y: &[f64]) -> Vec<(usize, f64)> {
    (1..y.len() - 1)
        .filter(|&k| (y[k] - y[k - 1]) * (y[k + 1] - y[k]) < 0.0)
        .map(|k| (k, y[k]))
        .collect()
}

#[test]
fn free_decay_after_a_torque_step_matches_the_first_mode() {
    // Vehicle preset in 1st, clutch 1 locked, engine torque stepped from 30 % to 80 % pedal: the
    // half-shaft torque overshoots and rings at the shuffle frequency. The fit (period between
    // extrema, logarithmic decrement of peak-to-trough swings) must agree with the modal analysis.
    let p = params("dct_vehicle.toml");
    let rpm = 1500.0;
    let g1 = &p.gears[0];
    let fd = &p.final_drive;
    let w_d = rpm * std::f64::consts::PI / 30.0 * g1.pinion_pitch_radius_m
        / g1.wheel_pitch_radius_m
        * fd.wo_pitch_radius_m
        / fd.d_pitch_radius_m;
    let init = InitialState {
        engine_speed_rpm: rpm,
        vehicle_speed_km_h: w_d * p.vehicle.wheel_radius_m / p.vehicle.axle_ratio * 3.6,
        odd_gear: 1,
        even_gear: 0,
        clutch1_force_n: 10_000.0,
        ..Default::default()
    };
    let mut d = DriveLine::new(&p, &init);
    let mode = d.modes_in_gear(1)[0].clone();
    let k_axle = p
        .axle
        .as_ref()
        .expect("vehicle preset has an axle")
        .stiffness_n_m_rad;
    let mut inputs = DriveLineInputs {
        clutch_force_cmd_n: [10_000.0, 0.0],
        synchro: [
            SynchroCommand {
                target_gear: 1,
                fork_force_n: 500.0,
            },
            SynchroCommand::default(),
        ],
        pedal: 0.3,
        ..Default::default()
    };
    let dt = 1e-4;
    let step_at = 5_000;
    let mut torque = Vec::new();
    for k in 0..step_at + 20_000 {
        if k == step_at {
            inputs.pedal = 0.8;
        }
        d.step(&inputs, dt);
        let th = d.angles_rad();
        if k >= step_at {
            torque.push(k_axle * (th[D] - th[V]));
        }
    }
    assert!(d.outputs().clutch[0].stuck, "clutch 1 stayed locked");
    // Firing-order ripple out: a 20 ms moving average (the shuffle is near 2.6 Hz).
    let w = 200;
    let smooth: Vec<f64> = torque
        .windows(w)
        .map(|s| s.iter().sum::<f64>() / w as f64)
        .collect();
    let ext = extrema(&smooth);
    assert!(ext.len() >= 5, "the step rings: {} extrema", ext.len());
    let swings: Vec<f64> = ext.windows(2).map(|e| (e[1].1 - e[0].1).abs()).collect();
    let half_periods: Vec<f64> = ext
        .windows(2)
        .map(|e| (e[1].0 - e[0].0) as f64 * dt)
        .collect();
    let n = swings.len().min(6);
    let fit_hz = 1.0 / (2.0 * half_periods[..n].iter().sum::<f64>() / n as f64);
    // Decrement per half period between successive swings, averaged; per full cycle twice that.
    let delta_half = (0..n - 1)
        .map(|i| (swings[i] / swings[i + 1]).ln())
        .sum::<f64>()
        / (n - 1) as f64;
    let delta = 2.0 * delta_half;
    let fit_zeta = delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt();
    eprintln!(
        "free decay in 1st: {fit_hz:.2} Hz, zeta {fit_zeta:.4}; modal: {:.2} Hz, zeta {:.4}; swings {:?} N m",
        mode.frequency_hz,
        mode.damping_ratio,
        swings[..n].iter().map(|s| format!("{s:.1}")).collect::<Vec<_>>()
    );
    assert!(
        (fit_hz - mode.frequency_hz).abs() < 0.05 * mode.frequency_hz,
        "frequency: fit {fit_hz:.2} Hz, modal {:.2} Hz",
        mode.frequency_hz
    );
    assert!(
        (fit_zeta - mode.damping_ratio).abs() < 0.2 * mode.damping_ratio,
        "damping ratio: fit {fit_zeta:.4}, modal {:.4}",
        mode.damping_ratio
    );
}
