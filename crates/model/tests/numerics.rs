//! Numerics you can trust: energy conservation without losses, energy balance with them, and
//! convergence of the rig statistics as the substep halves.

use dct_model::driveline::{pinion, wheel, BODY_COUNT, D, F, WE, WO};
use dct_model::rattle::MeshStats;
use dct_model::*;

fn plant_params() -> DriveLineParams {
    let p: DriveLineParams = toml::from_str(include_str!("../../../bench-configs/dct_paper.toml"))
        .expect("shipped plant config parses");
    p.validate().expect("shipped plant config is valid");
    p
}

fn rig_params() -> RigParams {
    let p: RigParams = toml::from_str(include_str!("../../../bench-configs/rig_fig3.toml"))
        .expect("shipped rig config parses");
    p.validate().expect("shipped rig config is valid");
    p
}

/// A lossless plant: no damping, no friction, no drag, no oil, no engine, no road load.
fn lossless() -> DriveLine {
    lossless_with(plant_params())
}

fn lossless_with(mut p: DriveLineParams) -> DriveLine {
    p.shafts.damping_ratio = 0.0;
    p.mesh.contact_damping_ratio = 0.0;
    // Dry teeth (no film), no drag, no oil between the clutch plates.
    p.mesh.film_semi_length_m = 0.0;
    p.drag.constant_nm = 0.0;
    p.drag.viscous_nm_s_rad_per_pa_s = 0.0;
    p.clutch1.open_drag_max_nm = 0.0;
    p.clutch2.open_drag_max_nm = 0.0;
    for s in p.synchronisers.iter_mut() {
        s.dog_damping_ratio = 0.0;
    }
    assert_eq!(p.solver.substep_s, 5e-6, "the shipped substep");
    let init = InitialState {
        engine_speed_rpm: 3000.0,
        vehicle_speed_km_h: 30.0,
        odd_gear: 1,
        even_gear: 2,
        ..Default::default()
    };
    let mut d = DriveLine::new(&p, &init);
    d.excitation.engine = false;
    d.excitation.road_load = false;
    // Twist the shafts and open some backlash so that everything vibrates and rattles.
    let mut theta = [0.0; BODY_COUNT];
    let mut omega = d.outputs().speed_rad_s;
    for g in 1..=6 {
        theta[pinion(g)] = 2e-5 * g as f64;
        omega[wheel(g)] += 3.0 * if g % 2 == 0 { 1.0 } else { -1.0 };
    }
    omega[WO] += 2.0;
    omega[WE] -= 2.0;
    omega[F] += 5.0;
    omega[D] += 0.1;
    d.set_state(theta, omega);
    d
}

/// Table A4's literal final-drive pinions (1.37e-5 kg m², omega h ~ 0.9 on their meshes at 5 us).
fn with_table_a4_pinions(mut p: DriveLineParams) -> DriveLineParams {
    p.final_drive.wo_inertia_kg_m2 = 1.37e-5;
    p.final_drive.we_inertia_kg_m2 = 1.37e-5;
    p
}

/// Runs a lossless plant for 3 s: impacts, worst relative energy error (infinite once it blew up).
fn lossless_run(mut d: DriveLine) -> (u64, f64) {
    let e0 = d.outputs().energy;
    let total0 = e0.kinetic_j + e0.elastic_j;
    let inputs = DriveLineInputs::default();
    let mut impacts = 0u64;
    let mut worst: f64 = 0.0;
    for _ in 0..30_000 {
        let o = d.step(&inputs, 1e-4);
        impacts += o
            .mesh
            .iter()
            .map(|m| u64::from(m.impacts_drive + m.impacts_back))
            .sum::<u64>();
        let e = o.energy;
        let err = ((e.kinetic_j + e.elastic_j) - total0).abs() / total0;
        if !err.is_finite() {
            return (impacts, f64::INFINITY);
        }
        worst = worst.max(err);
        assert!(
            e.dissipated_j.abs() < 1e-9 * total0,
            "nothing may dissipate in the lossless plant: {} J",
            e.dissipated_j
        );
        assert_eq!(e.work_in_j, 0.0);
    }
    let o = d.outputs();
    assert!(
        o.mesh.iter().all(|m| m.x_m.abs() < 1e-3) && o.speed_rad_s.iter().all(|w| w.is_finite()),
        "the rattle stays bounded: {:?}",
        o.mesh.map(|m| m.x_m)
    );
    (impacts, worst)
}

#[test]
fn energy_is_conserved_without_losses_over_three_seconds() {
    // The shipped plant: every mesh switches contact by the discrete gradient.
    let d = lossless();
    let omega_h: Vec<String> = (0..8)
        .map(|i| {
            let m = d.mesh(i);
            format!(
                "{:.2}",
                (m.mean_stiffness_n_m / m.equivalent_mass_kg).sqrt() * 5e-6
            )
        })
        .collect();
    eprintln!(
        "omega h of g1..g6, wo_d, we_d at 5 us: {}",
        omega_h.join(" ")
    );
    let (impacts, worst) = lossless_run(d);
    eprintln!("lossless: {impacts} impacts, worst relative energy error {worst:.2e}");
    assert!(impacts > 100, "the check must include impacts: {impacts}");
    assert!(worst <= 1e-6, "energy drifted by {worst:.2e}");
}

#[test]
fn light_final_drive_pinions_conserve_energy_only_with_the_discrete_gradient_switch() {
    // Table A4's literal 1.37e-5 kg m^2 pinions: a Wo-D contact lasts about three substeps. The
    // discrete gradient keeps the lossless run within 1e-6; the explicit switch pumps energy
    // into every impact and blows up within 1 s (and at 2.5 us within 2.5 s).
    let (impacts, worst) = lossless_run(lossless_with(with_table_a4_pinions(plant_params())));
    eprintln!("Table A4 pinions, discrete gradient: {impacts} impacts, worst {worst:.2e}");
    assert!(
        impacts > 100 && worst <= 1e-6,
        "energy drifted by {worst:.2e}"
    );
    let mut p = with_table_a4_pinions(plant_params());
    p.solver.discrete_gradient_above_omega_h = None;
    let (_, worst) = lossless_run(lossless_with(p));
    eprintln!("Table A4 pinions, explicit switch: worst relative energy error {worst:.2e}");
    assert!(
        worst > 1e-3,
        "expected the explicit switch to drift: {worst:.2e}"
    );
}

#[test]
fn rig_statistics_converge_as_the_substep_halves() {
    let run = |substep: f64| {
        let mut p = rig_params();
        p.solver.substep_s = substep;
        let mut rig = Rig::new(&p);
        let mut st = MeshStats::default();
        for _ in 0..20_000 {
            let o = rig.step(1e-4);
            if o.time_s > p.stats_from_s && o.time_s <= p.stats_to_s {
                st.add(&o.mesh);
            }
        }
        st.summary(p.stats_to_s - p.stats_from_s)
    };
    let coarse = run(10e-6);
    let base = run(5e-6);
    let fine = run(2.5e-6);
    let finest = run(1.25e-6);
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-30);
    eprintln!(
        "rms_x: {:.4e} {:.4e} {:.4e} {:.4e}",
        coarse.rms_x_m, base.rms_x_m, fine.rms_x_m, finest.rms_x_m
    );
    eprintln!(
        "impacts: {} {} {} {}",
        coarse.impacts, base.impacts, fine.impacts, finest.impacts
    );
    eprintln!(
        "mean impact speed: {:.4e} {:.4e} {:.4e} {:.4e}",
        coarse.mean_impact_speed_m_s,
        base.mean_impact_speed_m_s,
        fine.mean_impact_speed_m_s,
        finest.mean_impact_speed_m_s
    );
    assert!(finest.impacts > 10, "the rig must rattle");
    // Differences to the finest substep shrink as the substep halves (down to a noise floor of
    // 0.5 %: the rig's ~50 impacts make the mean impact speed's sampling noise that large), and
    // the default 5 us is within 1 % (rms x) and 2 % (impact speed) of it.
    let floor = 5e-3;
    for (name, f) in [
        (
            "rms_x",
            (|s: &dct_model::rattle::MeshSummary| s.rms_x_m)
                as fn(&dct_model::rattle::MeshSummary) -> f64,
        ),
        ("mean impact speed", |s| s.mean_impact_speed_m_s),
        ("rms xdot", |s| s.rms_xdot_m_s),
    ] {
        let d = [
            rel(f(&coarse), f(&finest)),
            rel(f(&base), f(&finest)),
            rel(f(&fine), f(&finest)),
        ];
        eprintln!(
            "{name}: relative differences to 1.25 us: {:.2e} {:.2e} {:.2e}",
            d[0], d[1], d[2]
        );
        assert!(
            d[1] <= d[0] + floor && d[2] <= d[1] + floor,
            "{name} does not converge: {d:?}"
        );
    }
    assert!(rel(base.rms_x_m, finest.rms_x_m) < 0.01);
    assert!(rel(base.mean_impact_speed_m_s, finest.mean_impact_speed_m_s) < 0.02);
    assert!(
        (base.impacts as f64 - finest.impacts as f64).abs() <= 0.05 * finest.impacts as f64 + 2.0
    );
}

#[test]
fn energy_balance_closes_with_all_losses_on() {
    // Engine at full load through a slipping clutch 1 into 1st, vehicle and road load, every
    // damper, the squeeze film, drag: work in = kinetic + elastic change + dissipated.
    let p = plant_params();
    let init = InitialState {
        engine_speed_rpm: 3000.0,
        vehicle_speed_km_h: 30.0,
        odd_gear: 1,
        even_gear: 2,
        clutch1_force_n: 3000.0,
        ..Default::default()
    };
    let mut d = DriveLine::new(&p, &init);
    let e0 = d.outputs().energy;
    let inputs = DriveLineInputs {
        pedal: 1.0,
        clutch_force_cmd_n: [3000.0, 0.0],
        synchro: [
            SynchroCommand {
                target_gear: 1,
                fork_force_n: 500.0,
            },
            SynchroCommand {
                target_gear: 2,
                fork_force_n: 500.0,
            },
        ],
        ..Default::default()
    };
    for _ in 0..10_000 {
        d.step(&inputs, 1e-4);
    }
    let e = d.outputs().energy;
    let work = e.work_in_j - e0.work_in_j;
    let residual = work
        - (e.kinetic_j - e0.kinetic_j)
        - (e.elastic_j - e0.elastic_j)
        - (e.dissipated_j - e0.dissipated_j);
    eprintln!(
        "work in {work:.1} J, dissipated {:.1} J, residual {residual:.3} J ({:.2e})",
        e.dissipated_j - e0.dissipated_j,
        residual / work
    );
    assert!(
        work > 1e4 && e.dissipated_j - e0.dissipated_j > 1e3,
        "a run with real work and real losses"
    );
    assert!(
        residual.abs() < 1e-3 * work,
        "energy balance residual {residual} J of {work} J"
    );
}
