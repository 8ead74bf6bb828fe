//! The paper's results, reproduced in lockstep from `summary.json`-shaped data: the rattle map of
//! Figs. 4-7, strategy (b) against (a), and rattle energy at the mesh frequency (Figs. 13-15).

use dct_bench::lockstep::{run_driveline, LockstepRun};
use dct_bench::paper::events;
use dct_bench::quality::BandRms;
use dct_bench::summary::{PhaseRecord, RunSummary};
use dct_model::driveline::CL1;
use dct_scenario::{PlantSpec, Scenario};
use std::path::Path;
use std::sync::OnceLock;

fn scenario(name: &str) -> Scenario {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("bench-configs/scenarios/{name}.toml"));
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn run(name: &str) -> LockstepRun {
    run_driveline(&scenario(name), true, &mut |_| {}).unwrap_or_else(|e| panic!("{e}"))
}

fn runup_a() -> &'static LockstepRun {
    static RUN: OnceLock<LockstepRun> = OnceLock::new();
    RUN.get_or_init(|| run("runup_a"))
}

fn runup_b() -> &'static LockstepRun {
    static RUN: OnceLock<LockstepRun> = OnceLock::new();
    RUN.get_or_init(|| run("runup_b"))
}

/// Goes through summary.json, as a CI script would.
fn as_json(s: &RunSummary) -> RunSummary {
    let text = serde_json::to_string(s).expect("summary serialises");
    serde_json::from_str(&text).expect("summary.json parses back")
}

fn phase<'a>(s: &'a RunSummary, name: &str) -> &'a PhaseRecord {
    s.phases.iter().find(|p| p.name == name).unwrap_or_else(|| {
        panic!(
            "no phase `{name}` in {:?}",
            s.phases.iter().map(|p| &p.name).collect::<Vec<_>>()
        )
    })
}

fn set(v: &[String]) -> Vec<&str> {
    let mut v: Vec<&str> = v.iter().map(String::as_str).collect();
    v.sort();
    v
}

#[test]
fn rattle_map_of_the_first_shift_classifies_as_the_paper_says() {
    let s = as_json(&runup_a().summary);
    // Fig. 4, 1st gear running: the unloaded gears of the loaded odd shaft rattle, the even
    // shaft is quiet. (The paper also has We rattling here; this model's We floats free and
    // quiet: see docs/model.md, "Where the model and the paper differ".)
    for name in ["launch 1", "running 1"] {
        let p = phase(&s, name);
        assert_eq!(set(&p.rattling), ["g3", "g5"], "{name}: {p:?}");
        for m in ["g1", "wo_d"] {
            assert!(
                p.loaded.iter().any(|l| l == m),
                "{name}: {m} carries the torque: {p:?}"
            );
        }
        for m in ["g2", "g4", "g6"] {
            assert!(
                p.quiet.iter().any(|l| l == m),
                "{name}: {m} on the idle even shaft is quiet: {p:?}"
            );
        }
    }
    // Before Fig. 5: the synchronisation of 2nd (fork travel, cone slipping, dog not engaged).
    // CHANGE DETECTOR, not a paper check: the paper has no figure of this phase; the set is
    // this model's output (the cone's Coulomb torque pulls the even shaft up from rest and
    // holds g2 on its back flank, ~470 N: g2 does not rattle, the free wheels of both shafts
    // do; docs/model.md). Update it when the model changes it, saying why.
    let sync = phase(&s, "synchronising 2");
    assert_eq!(sync.kind, "synchronising");
    assert_eq!(
        set(&sync.rattling),
        ["g3", "g4", "g5", "g6"],
        "change detector (model output): {sync:?}"
    );
    // Fig. 5, 2nd pre-selected (dog engaged, 1st still running, waiting for the crossing): the
    // even shaft, now driven from We through g2, rattles as well: the worst phase.
    let pre = phase(&s, "preselect 2");
    assert_eq!(pre.kind, "preselect");
    assert!(
        (sync.t1_s - pre.t0_s).abs() < 1e-9,
        "pre-selected right after the synchronisation: {sync:?} {pre:?}"
    );
    let rec = &runup_a().recording;
    let k0 = rec
        .t_s
        .iter()
        .position(|&t| t > pre.t0_s)
        .expect("phase in the run");
    let k1 = rec
        .t_s
        .iter()
        .rposition(|&t| t < pre.t1_s)
        .expect("phase in the run");
    assert!(
        k1 > k0 + 200,
        "2nd engaged for more than a rattle window (20 ms) before the crossing: {pre:?}"
    );
    assert!(
        rec.engaged_gear[k0..=k1].iter().all(|g| *g == [1, 2]),
        "1st and 2nd engaged through the phase"
    );
    // The paper has g2, g4, g6 rattling with the odd gears. Here g2, g3, g5 (and We) rattle;
    // g4 and g6 impact in every 20 ms window, hundreds of times a second, but softer than the
    // 1 mm/s that counts as rattle: the heavier We of Table A1 drives the even shaft more
    // smoothly (docs/model.md, "Where the model and the paper differ").
    for m in ["g2", "g3", "g5"] {
        assert!(
            pre.rattling.iter().any(|r| r == m),
            "preselect 2: {m} rattles: {pre:?}"
        );
    }
    for m in ["g4", "g6"] {
        assert!(
            pre.impacts_per_s[m] > 100.0 && pre.rattle_persistence[m] > 0.9,
            "preselect 2: {m} impacts in every window: {pre:?}"
        );
    }
    for m in ["g1", "wo_d"] {
        assert!(
            pre.loaded.iter().any(|l| l == m),
            "preselect 2: {m} carries the torque: {pre:?}"
        );
    }
    // Fig. 6, crossing: 3rd and 5th of the odd shaft, 4th and 6th of the even.
    let cross = phase(&s, "crossing 1-2");
    assert_eq!(set(&cross.rattling), ["g3", "g4", "g5", "g6"], "{cross:?}");
    // Fig. 7, 2nd running: only 4th and 6th.
    let run2 = phase(&s, "running 2");
    assert_eq!(set(&run2.rattling), ["g4", "g6"], "{run2:?}");
    let worst = [phase(&s, "running 1"), sync, pre, cross, run2]
        .iter()
        .map(|p| p.rattling.len())
        .max();
    assert_eq!(
        worst,
        Some(pre.rattling.len()),
        "pre-selection is the worst phase"
    );
}

#[test]
fn second_gear_engaged_while_first_runs_rattles_with_third_and_fifth() {
    // The state of the paper's Fig. 5 caption ("1st gear running, 2nd gear pre-selected") with
    // 2nd's dog engaged: in (b) it lasts from the start to the 1-2 crossing. The even shaft is
    // driven from We through g2 and bounces on it.
    let r = runup_b();
    let s = as_json(&r.summary);
    let p = phase(&s, "running 1");
    let rec = &r.recording;
    let k0 = rec
        .t_s
        .iter()
        .position(|&t| t > p.t0_s)
        .expect("phase in the run");
    let k1 = rec
        .t_s
        .iter()
        .rposition(|&t| t <= p.t1_s)
        .expect("phase in the run");
    assert!(k1 > k0 + 1000, "a phase of at least 0.1 s: {p:?}");
    assert!(
        rec.engaged_gear[k0..=k1].iter().all(|g| *g == [1, 2]),
        "1st and 2nd engaged through the phase"
    );
    // The paper's caption has 2nd rattling here. In this model the even shaft (0.015 kg m^2
    // with its wheels) is accelerated with the vehicle through g2, which that holds on its back
    // flank (about 2 N m on the 20.6 mm pinion, ~95 N): loaded, not rattling (docs/model.md).
    for m in ["g3", "g5"] {
        assert!(
            p.rattling.iter().any(|r| r == m),
            "running 1 with 2nd engaged: {m} rattles: {p:?}"
        );
    }
    for m in ["g1", "g2", "wo_d"] {
        assert!(
            p.loaded.iter().any(|l| l == m),
            "{m} carries the torque: {p:?}"
        );
    }
}

#[test]
fn we_rattles_in_first_gear_with_the_vehicle_preset_and_not_with_the_rigid_vehicle() {
    // Fig. 4 (1st running): g3 and g5 rattle, the even shaft is quiet but W_even. With the
    // half-shafts and tyres of dct_vehicle.toml the light differential follows the gearbox's
    // firing-order ripple and We rattles on it; with the paper's rigid D it cannot.
    let s = as_json(&run("first_gear_vehicle").summary);
    let p = phase(&s, "running 1");
    eprintln!("vehicle preset, running 1: {p:?}");
    assert!(
        p.t1_s - p.t0_s >= 0.3,
        "a 1st-running window of 0.3 s: {p:?}"
    );
    assert_eq!(set(&p.rattling), ["g3", "g5", "we_d"], "{p:?}");
    assert_eq!(set(&p.loaded), ["g1", "wo_d"], "{p:?}");
    assert_eq!(set(&p.quiet), ["g2", "g4", "g6"], "{p:?}");
    let rigid = as_json(&runup_a().summary);
    let r = phase(&rigid, "running 1");
    assert!(
        !r.rattling.iter().any(|m| m == "we_d"),
        "the paper preset's We is quiet in 1st: {r:?}"
    );
}

/// The odd shaft's pre-selection of 3rd (the report's definition, `dct_bench::paper::events`).
fn third_preselection(r: &LockstepRun) -> std::ops::Range<usize> {
    events::third_preselection(&r.recording).expect("3rd engages in the run-up")
}

#[test]
fn strategy_b_lowers_the_odd_shaft_oscillation_of_the_3rd_gear_preselection() {
    // The paper: (b) cuts the shaft-speed fluctuation of the 3rd-gear pre-selection on the odd
    // shaft by about 40 %. The same event in both runs, the same zero-phase band RMS as
    // summary.json's (band from the scenario's [quality]); not tuned toward the 40 %.
    let mut rms = Vec::new();
    for (name, r) in [("a", runup_a()), ("b", runup_b())] {
        let sc = scenario(&format!("runup_{name}"));
        let ticks = third_preselection(r);
        let mut band = BandRms::new(sc.quality.oscillation_band_hz, sc.tick_s());
        for k in ticks.clone() {
            band.push(r.recording.speed_rad_s[k][CL1]);
        }
        let v = band.rms();
        eprintln!(
            "({name}) 3rd-gear pre-selection {:.3}-{:.3} s: odd shaft {v:.3} rad/s rms",
            r.recording.t_s[ticks.start], r.recording.t_s[ticks.end]
        );
        assert!(
            ticks.len() > 100,
            "({name}) a pre-selection of {} ticks",
            ticks.len()
        );
        rms.push(v);
    }
    let ratio = rms[1] / rms[0];
    eprintln!(
        "(b)/(a) = {ratio:.2}: a reduction of {:.0} % (paper: about 40 %)",
        100.0 * (1.0 - ratio)
    );
    assert!(
        ratio < 1.0,
        "the paper's direction: (b) below (a), got (b)/(a) = {ratio:.2}"
    );
    // Whole shifts, for information only: in (a) a shift includes the synchronisation of the
    // next gear and in (b) it does not, so the shifts are not the same event.
    let (a, b) = (as_json(&runup_a().summary), as_json(&runup_b().summary));
    assert_eq!(
        (a.final_gear, b.final_gear),
        (4, 4),
        "both run-ups reach 4th"
    );
    for (sa, sb) in a.shifts.iter().zip(&b.shifts) {
        eprintln!(
            "shift {}-{} (not the same event): (a) {:.2} rad/s, (b) {:.2} rad/s",
            sa.from, sa.to, sa.speed_oscillation_rms_rad_s, sb.speed_oscillation_rms_rad_s
        );
    }
}

#[test]
fn gear_2_ridge_sits_at_teeth_times_shaft_speed_in_the_1_2_shift() {
    // The paper's example (Fig. 13): gear 2's rattle frequency is shaft speed x teeth (500 rpm x
    // 19, about 160 Hz) between 2 and 2.6 s, the synchronisation of 2nd and the 1-2 crossing. The
    // same event here starts at "synchronising 2" and ends with "inertia 1-2" (1.41-2.22 s: the
    // reference TCU shifts earlier than the paper's timeline). Checked where no engine order
    // (the engine's firing orders 2, 4, 6, ... x crank speed) lies within two frequency bins of
    // the mesh frequency, so that the ridge cannot be the engine's: there the ridge must sit
    // within one bin of 19 x the even shaft's speed.
    let r = runup_a();
    let sc = scenario("runup_a");
    let PlantSpec::DriveLine { params, .. } = &sc.plant else {
        unreachable!("run-up is a driveline scenario")
    };
    let teeth = f64::from(params.gears[1].pinion_teeth);
    let s = &r.summary;
    let (t0, t1) = (
        phase(s, "synchronising 2").t0_s,
        phase(s, "inertia 1-2").t1_s,
    );
    let c = events::ridge_against_mesh_frequency(r, sc.rate_hz, 2, teeth, t0, t1)
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "1-2 shift {t0:.3}-{t1:.3} s: {} instants checked, {} with the g2 ridge within one bin ({:.1} %) of 19 x shaft speed, {} skipped (an engine order within two bins, or below the band); worst {:.1} bins",
        c.checked, c.within, 100.0 * c.bin, c.skipped, c.worst_bins
    );
    assert!(
        c.checked >= 20,
        "at least 0.1 s of the shift checked: {} instants",
        c.checked
    );
    assert!(
        c.within as f64 >= 0.9 * c.checked as f64,
        "the ridge sits at the mesh frequency at only {} of {} instants",
        c.within,
        c.checked
    );
}

#[test]
fn run_up_energy_balance_closes_within_a_tenth_of_a_percent() {
    let e = as_json(&runup_a().summary).energy;
    eprintln!("run-up (a): work in {:.0} J, kinetic {:.0} J, elastic {:.2} J, dissipated {:.0} J, balance error {:.2e}", e.work_in_j, e.kinetic_change_j, e.elastic_change_j, e.dissipated_j, e.balance_error);
    assert!(e.work_in_j > 1e5 && e.dissipated_j > 1e4);
    assert!(
        e.balance_error.abs() < 1e-3,
        "balance error {}",
        e.balance_error
    );
}

#[test]
fn each_upshift_follows_the_last_and_slips_its_oncoming_clutch() {
    let s = as_json(&runup_a().summary);
    let gears: Vec<(u8, u8)> = s.shifts.iter().map(|sh| (sh.from, sh.to)).collect();
    assert_eq!(
        gears,
        [(1, 2), (2, 3), (3, 4)],
        "the run-up's upshifts in order"
    );
    for w in s.shifts.windows(2) {
        assert!(
            w[1].t_start_s >= w[0].t_end_s,
            "shifts do not overlap: {w:?}"
        );
    }
    for sh in &s.shifts {
        assert!(sh.t_end_s > sh.t_start_s, "{sh:?}");
        assert!(
            sh.clutch_slip_energy_j > 100.0,
            "an upshift slips its oncoming clutch: {sh:?}"
        );
        // A power-on upshift keeps driving: the output torque dips but never reverses.
        assert!((0.0..=1.0).contains(&sh.torque_interruption), "{sh:?}");
    }
}

/// CHANGE DETECTOR, not a paper check: the paper does not give the run-ups' rattle energy.
/// With the final-drive inertias of Table A1 the two strategies rattle alike over the run-up
/// ((a) 3.56 J, (b) 3.87 J when this was written, both mostly in "running 3"; docs/model.md);
/// before, with Table A4's light We, (a) rattled 32 J in one pre-selection. A change that
/// moves the ratio out of 0.5..2 must say why.
#[test]
fn change_detector_strategies_a_and_b_rattle_alike_over_the_runup() {
    let energy = |s: &RunSummary| s.rattle_energy_j();
    let (a, b) = (
        energy(&as_json(&runup_a().summary)),
        energy(&as_json(&runup_b().summary)),
    );
    eprintln!("rattle impact energy over the run-up: (a) {a:.2} J, (b) {b:.2} J");
    assert!(a > 0.0 && b > 0.0, "(a) {a} J, (b) {b} J");
    assert!((0.5..=2.0).contains(&(b / a)), "(a) {a} J, (b) {b} J");
}
