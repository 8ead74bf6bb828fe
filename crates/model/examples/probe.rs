//! Exploration: runs the rig and a crude open-loop run-up, prints figures.
use dct_model::rattle::MeshStats;
use dct_model::*;
use std::time::Instant;

fn main() {
    let rig_p: RigParams =
        toml::from_str(include_str!("../../../bench-configs/rig_fig3.toml")).unwrap();
    rig_p.validate().unwrap();
    let mut rig = Rig::new(&rig_p);
    let mut st = MeshStats::default();
    let t0 = Instant::now();
    for _ in 0..20000 {
        let o = rig.step(1e-4);
        if o.time_s > 0.5 {
            st.add(&o.mesh);
        }
    }
    println!("rig {:?} wall {:?}", st.summary(1.5), t0.elapsed());

    let p: DriveLineParams =
        toml::from_str(include_str!("../../../bench-configs/dct_paper.toml")).unwrap();
    p.validate().unwrap();
    let init = InitialState {
        engine_speed_rpm: 4000.0,
        odd_gear: 1,
        ..Default::default()
    };
    let mut d = DriveLine::new(&p, &init);
    let mut inp = DriveLineInputs {
        pedal: 1.0,
        ..Default::default()
    };
    let mut stats = [MeshStats::default(); 8];
    let t0 = Instant::now();
    for k in 0..100_000u64 {
        let t = k as f64 * 1e-4;
        inp.clutch_force_cmd_n[0] = (t / 1.0).min(1.0) * 10000.0;
        if t > 2.0 {
            inp.synchro[1] = SynchroCommand {
                target_gear: 2,
                fork_force_n: 500.0,
            };
        }
        let o = d.step(&inp, 1e-4);
        if t > 1.8 && t < 2.0 {
            for i in 0..8 {
                stats[i].add(&o.mesh[i]);
            }
        }
        if k % 2000 == 0 {
            let e = o.energy;
            println!("t={:.2} f={:.0} cl1={:.0} cl2={:.0} D={:.1} v={:.1}km/h T1={:.0} F1={:.0} load={:.2} sync={:?} bal={:.4}",
                o.time_s, o.speed_rad_s[0]*30.0/3.14159, o.speed_rad_s[1]*30.0/3.14159, o.speed_rad_s[2]*30.0/3.14159, o.speed_rad_s[17], o.vehicle_speed_m_s*3.6,
                o.clutch[0].torque_nm, o.clutch[0].clamp_force_n, o.engine_load, o.synchro[1].state,
                (e.work_in_j - (e.kinetic_j + e.elastic_j - 0.0) - e.dissipated_j));
        }
    }
    println!("wall {:?}", t0.elapsed());
    for i in 0..8 {
        let s = stats[i].summary(0.2);
        println!(
            "{} imp/s {:.0} cf {:.2} drive {:.2} back {:.2} v {:.4}",
            dct_model::driveline::MESH_NAMES[i],
            s.impacts_per_s,
            s.contact_fraction,
            s.drive_contact_fraction,
            s.back_contact_fraction,
            s.mean_impact_speed_m_s
        );
    }
}
