//! Every kind of broken config is refused with a message naming the file and the key.

use dct_scenario::Scenario;
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench-configs")
}

/// Copies the paper's configs into a temp dir with one edit to the plant file, then loads the
/// run-up scenario and returns the error text.
fn error_with_plant_edit(edit: impl Fn(String) -> String) -> String {
    let dir = tempfile::tempdir().unwrap();
    let plant = std::fs::read_to_string(configs().join("dct_paper.toml")).unwrap();
    std::fs::write(dir.path().join("dct_paper.toml"), edit(plant)).unwrap();
    std::fs::copy(
        configs().join("tcu_reference.toml"),
        dir.path().join("tcu_reference.toml"),
    )
    .unwrap();
    let scen = std::fs::read_to_string(configs().join("scenarios/runup_a.toml")).unwrap();
    std::fs::create_dir(dir.path().join("scenarios")).unwrap();
    let spath = dir.path().join("scenarios/runup_a.toml");
    std::fs::write(&spath, scen).unwrap();
    match Scenario::load(&spath) {
        Ok(_) => panic!("the broken config was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_scenarios_load() {
    for s in ["runup_a", "runup_b", "rig_fig3"] {
        Scenario::load(&configs().join(format!("scenarios/{s}.toml")))
            .unwrap_or_else(|e| panic!("{s}: {e}"));
    }
}

#[test]
fn unknown_key() {
    let m = error_with_plant_edit(|s| s.replace("[shafts]\n", "[shafts]\nk99_n_m_rad = 1.0\n"));
    assert!(
        m.contains("dct_paper.toml") && m.contains("k99_n_m_rad") && m.contains("shafts"),
        "{m}"
    );
}

#[test]
fn missing_value() {
    let m = error_with_plant_edit(|s| s.replace("k13_n_m_rad = 1.5e5", ""));
    assert!(
        m.contains("dct_paper.toml") && m.contains("k13_n_m_rad"),
        "{m}"
    );
}

#[test]
fn negative_inertia() {
    let m = error_with_plant_edit(|s| {
        s.replace(
            "wheel_inertia_kg_m2 = 1.36e-3",
            "wheel_inertia_kg_m2 = -1.36e-3",
        )
    });
    assert!(
        m.contains("dct_paper.toml: key `gears[0].wheel_inertia_kg_m2`"),
        "{m}"
    );
}

#[test]
fn zero_backlash() {
    let m =
        error_with_plant_edit(|s| s.replace("half_backlash_m = 40e-6", "half_backlash_m = 0.0"));
    assert!(m.contains("key `mesh.half_backlash_m`"), "{m}");
}

#[test]
fn zero_substep() {
    let m = error_with_plant_edit(|s| s.replace("substep_s = 5e-6", "substep_s = 0.0"));
    assert!(m.contains("key `solver.substep_s`"), "{m}");
}

#[test]
fn gear_naming_no_synchroniser() {
    let m = error_with_plant_edit(|s| {
        s.replace("synchroniser = \"sync4\"", "synchroniser = \"sync9\"")
    });
    assert!(
        m.contains("key `gears[3].synchroniser`") && m.contains("sync9"),
        "{m}"
    );
}

#[test]
fn broken_scenario_keys() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.toml");
    std::fs::write(&p, "name = \"x\"\nrig = \"r.toml\"\nduration_s = -1.0\nrate_hz = 10000.0\n[rattle]\nrattle_impacts_per_s = 1.0\nloaded_contact_fraction = 0.9\nrattle_min_impact_speed_m_s = 0.0\nloaded_min_force_n = 1.0\nrattle_window_s = 0.02\nrattle_persistence = 0.5\n").unwrap();
    let m = Scenario::load(&p).unwrap_err().to_string();
    assert!(m.contains("s.toml: key `duration_s`"), "{m}");
    std::fs::write(&p, "name = \"x\"\nrig = \"missing.toml\"\nduration_s = 1.0\nrate_hz = 10000.0\n[rattle]\nrattle_impacts_per_s = 1.0\nloaded_contact_fraction = 0.9\nrattle_min_impact_speed_m_s = 0.0\nloaded_min_force_n = 1.0\nrattle_window_s = 0.02\nrattle_persistence = 0.5\n").unwrap();
    let m = Scenario::load(&p).unwrap_err().to_string();
    assert!(m.contains("missing.toml: cannot read"), "{m}");
}

#[test]
fn an_unknown_tcu_clock_is_refused_with_file_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    for f in ["dct_paper.toml", "tcu_reference.toml"] {
        std::fs::copy(configs().join(f), dir.path().join(f)).unwrap();
    }
    std::fs::create_dir(dir.path().join("scenarios")).unwrap();
    let scen = std::fs::read_to_string(configs().join("scenarios/runup_a.toml")).unwrap();
    let spath = dir.path().join("scenarios/runup_a.toml");
    let load = |clock: &str| {
        let text = scen.replace("[tcu]\n", &format!("[tcu]\nclock = \"{clock}\"\n"));
        std::fs::write(&spath, text).unwrap();
        Scenario::load(&spath)
    };
    let ok = load("virtual").expect("clock = virtual loads");
    assert!(matches!(
        ok.plant,
        dct_scenario::PlantSpec::DriveLine {
            clock: dct_scenario::TcuClock::Virtual,
            ..
        }
    ));
    let m = load("simulated").map(|_| ()).unwrap_err().to_string();
    assert!(
        m.contains("runup_a.toml") && m.contains("clock") && m.contains("line"),
        "{m}"
    );
}
