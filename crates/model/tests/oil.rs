//! Oil temperature matters: cold oil is thicker, its squeeze film cushions the tooth impacts
//! harder, so rattle is softer than in hot oil (docs/model.md, "Oil").

use dct_model::rattle::MeshStats;
use dct_model::*;

fn load<T: serde::de::DeserializeOwned>(file: &str) -> T {
    let path = format!("{}/../../bench-configs/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The rig of Fig. 3 at an oil temperature: impacts, mean impact speed (m/s), impact power (W).
fn rig_at(temperature_c: f64) -> (u64, f64, f64) {
    let mut p: RigParams = load("rig_fig3.toml");
    p.oil.temperature_c = temperature_c;
    p.validate().expect("valid rig");
    let mut rig = Rig::new(&p);
    let m_eq = rig.mesh().equivalent_mass_kg;
    let mut st = MeshStats::default();
    for _ in 0..20_000 {
        let o = rig.step(1e-4);
        if o.time_s > p.stats_from_s && o.time_s <= p.stats_to_s {
            st.add(&o.mesh);
        }
    }
    let s = st.summary(p.stats_to_s - p.stats_from_s);
    (
        s.impacts,
        s.mean_impact_speed_m_s,
        0.5 * m_eq * s.impact_speed2_per_s,
    )
}

/// One second of the driveline in 1st at full load (clutch 1 closed, even shaft in neutral):
/// impact power of g3 and g5, the idle odd wheels that rattle there (W).
fn first_gear_at(temperature_c: f64) -> f64 {
    let p: DriveLineParams = load("dct_paper.toml");
    let init = InitialState {
        engine_speed_rpm: 3000.0,
        vehicle_speed_km_h: 3000.0 / 3.909 / 0.8975 * std::f64::consts::PI / 30.0 * 0.31 / 3.7
            * 3.6,
        odd_gear: 1,
        clutch1_force_n: 10_000.0,
        oil_temperature_c: Some(temperature_c),
        ..Default::default()
    };
    init.validate("initial").expect("valid initial state");
    let mut d = DriveLine::new(&p, &init);
    let inputs = DriveLineInputs {
        clutch_force_cmd_n: [10_000.0, 0.0],
        synchro: [
            SynchroCommand {
                target_gear: 1,
                fork_force_n: 500.0,
            },
            SynchroCommand::default(),
        ],
        pedal: 1.0,
        ..Default::default()
    };
    let mut st = [MeshStats::default(); 2];
    for k in 0..10_000 {
        let o = d.step(&inputs, 1e-4);
        assert_eq!(
            o.oil_temperature_c, temperature_c,
            "the plant reports its oil"
        );
        if k >= 2_000 {
            st[0].add(&o.mesh[2]);
            st[1].add(&o.mesh[4]);
        }
    }
    [2, 4]
        .iter()
        .zip(&st)
        .map(|(&i, s)| 0.5 * d.mesh(i).equivalent_mass_kg * s.summary(0.8).impact_speed2_per_s)
        .sum()
}

#[test]
fn cold_oil_damps_rattle_more_than_hot_oil() {
    let p: DriveLineParams = load("dct_paper.toml");
    let mu = |t: f64| oil::dynamic_viscosity_pa_s(&p.oil, t);
    let (cold_c, hot_c) = (20.0, 90.0);
    let cold = rig_at(cold_c);
    let hot = rig_at(hot_c);
    eprintln!(
        "rig (Fig. 3): {cold_c} degC ({:.4} Pa s): {} impacts, mean impact speed {:.2} mm/s, impact power {:.3e} W; {hot_c} degC ({:.4} Pa s): {} impacts, {:.2} mm/s, {:.3e} W",
        mu(cold_c),
        cold.0,
        cold.1 * 1e3,
        cold.2,
        mu(hot_c),
        hot.0,
        hot.1 * 1e3,
        hot.2
    );
    assert!(hot.0 > 10, "the rig rattles in hot oil");
    assert!(
        cold.1 < 0.8 * hot.1 && cold.2 < 0.7 * hot.2,
        "cold oil cushions the impacts: {cold:?} vs {hot:?}"
    );
    let (cold_w, hot_w) = (first_gear_at(cold_c), first_gear_at(hot_c));
    eprintln!(
        "driveline in 1st, full load: g3 + g5 impact power {cold_w:.3} W at {cold_c} degC, {hot_w:.3} W at {hot_c} degC"
    );
    assert!(
        hot_w > 0.0 && cold_w < 0.8 * hot_w,
        "cold oil damps the idle wheels' rattle: {cold_w} vs {hot_w} W"
    );
}
