//! `summary.json`: what a run shows about rattle, shifts and energy.

use dct_model::driveline::{EnergyLedger, MESH_COUNT, MESH_NAMES};
use dct_model::modal::Mode;
use dct_model::rattle::{MeshCondition, MeshStats, MeshSummary, RattleThresholds};
use dct_model::{DriveLine, DriveLineOutputs};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One phase of a run (TCU phase with constant gear and target), with the rattle map.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PhaseRecord {
    pub name: String,
    pub kind: String,
    pub gear: u8,
    pub target_gear: u8,
    pub t0_s: f64,
    pub t1_s: f64,
    pub loaded: Vec<String>,
    pub rattling: Vec<String>,
    pub quiet: Vec<String>,
    /// Impacts per second of each mesh in this phase.
    pub impacts_per_s: BTreeMap<String, f64>,
    /// Share of the phase's sub-windows in which each mesh impacted.
    pub rattle_persistence: BTreeMap<String, f64>,
    /// Rattle index: impact power of the rattling meshes, Σ ½ m_eq v² per second (W).
    pub rattle_index_w: f64,
    /// Impact power of each mesh, rattling or not: ½ m_eq Σ v² per second (W).
    #[serde(default)]
    pub impact_power_w: BTreeMap<String, f64>,
    /// Zero-phase band RMS of the odd (Cl1) and even (Cl2) input shaft's speed over the
    /// phase (rad/s; band `[quality] oscillation_band_hz`).
    #[serde(default)]
    pub odd_shaft_oscillation_rms_rad_s: f64,
    #[serde(default)]
    pub even_shaft_oscillation_rms_rad_s: f64,
}

impl PhaseRecord {
    pub fn new(
        name: String,
        kind: &str,
        gear: u8,
        target_gear: u8,
        t0_s: f64,
        t1_s: f64,
    ) -> PhaseRecord {
        PhaseRecord {
            name,
            kind: kind.to_string(),
            gear,
            target_gear,
            t0_s,
            t1_s,
            loaded: vec![],
            rattling: vec![],
            quiet: vec![],
            impacts_per_s: BTreeMap::new(),
            rattle_persistence: BTreeMap::new(),
            rattle_index_w: 0.0,
            impact_power_w: BTreeMap::new(),
            odd_shaft_oscillation_rms_rad_s: 0.0,
            even_shaft_oscillation_rms_rad_s: 0.0,
        }
    }

    /// Adds one mesh's statistics; `equivalent_mass_kg` weighs its impacts in the rattle index.
    pub fn add_mesh(
        &mut self,
        mesh: &str,
        s: &MeshSummary,
        t: &RattleThresholds,
        equivalent_mass_kg: f64,
    ) {
        let condition = s.classify(t);
        let impact_power_w = 0.5 * equivalent_mass_kg * s.impact_speed2_per_s;
        if condition == MeshCondition::Rattling {
            self.rattle_index_w += impact_power_w;
        }
        self.impact_power_w.insert(mesh.to_string(), impact_power_w);
        let list = match condition {
            MeshCondition::Loaded => &mut self.loaded,
            MeshCondition::Rattling => &mut self.rattling,
            MeshCondition::Quiet => &mut self.quiet,
        };
        list.push(mesh.to_string());
        self.impacts_per_s.insert(mesh.to_string(), s.impacts_per_s);
        self.rattle_persistence
            .insert(mesh.to_string(), s.rattle_persistence);
    }

    /// Rattle impact energy of the phase: its rattle index times its duration (J).
    pub fn rattle_energy_j(&self) -> f64 {
        self.rattle_index_w * (self.t1_s - self.t0_s)
    }

    /// Condition of a mesh in this phase.
    pub fn condition(&self, mesh: &str) -> Option<MeshCondition> {
        let has = |l: &Vec<String>| l.iter().any(|m| m == mesh);
        if has(&self.loaded) {
            Some(MeshCondition::Loaded)
        } else if has(&self.rattling) {
            Some(MeshCondition::Rattling)
        } else if has(&self.quiet) {
            Some(MeshCondition::Quiet)
        } else {
            None
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShiftRecord {
    pub from: u8,
    pub to: u8,
    pub t_start_s: f64,
    pub t_end_s: f64,
    pub duration_s: f64,
    /// False when the shift did not complete: the run ended first (its figures cover what
    /// was run), or the TCU gave up the pre-selection for another shift before crossing.
    pub completed: bool,
    /// Input-shaft speed oscillation over the shift: zero-phase band RMS (band `[quality]
    /// oscillation_band_hz`, so that the synchronisation's speed ramp does not count), the
    /// RMS of both shafts together, and each shaft's (rad/s).
    pub speed_oscillation_rms_rad_s: f64,
    #[serde(default)]
    pub odd_shaft_oscillation_rms_rad_s: f64,
    #[serde(default)]
    pub even_shaft_oscillation_rms_rad_s: f64,
    /// Output (final-drive) torque, 20 ms filtered, when the shift began and its minimum (N m).
    pub output_torque_before_nm: f64,
    pub output_torque_min_nm: f64,
    /// 1 − min / before: 0 no dip, 1 the drive torque fell to zero (a torque hole).
    pub torque_interruption: f64,
    /// Heat in both clutches during the shift (J).
    pub clutch_slip_energy_j: f64,
    /// Largest torque with which the clutches fought each other (N m).
    pub tie_up_nm: f64,
    /// What the passenger felt: jerk, dip, shuffle, VDV, slip time (docs/scenarios.md).
    #[serde(default)]
    pub quality: dct_scenario::ShiftQuality,
}

/// A launch (the TCU's launch phase: pulling away on the clutch).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LaunchRecord {
    pub t_start_s: f64,
    pub t_end_s: f64,
    pub duration_s: f64,
    /// False when the run ended during the launch.
    pub completed: bool,
    /// Heat in both clutches during the launch (J).
    pub clutch_slip_energy_j: f64,
    pub quality: dct_scenario::ShiftQuality,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct EnergySummary {
    pub work_in_j: f64,
    pub kinetic_change_j: f64,
    pub elastic_change_j: f64,
    pub dissipated_j: f64,
    /// (work in − kinetic change − elastic change − dissipated) / work in.
    pub balance_error: f64,
}

impl EnergySummary {
    /// From the ledgers at the start and the end of a run.
    pub fn between(start: &EnergyLedger, end: &EnergyLedger) -> EnergySummary {
        let work_in_j = end.work_in_j - start.work_in_j;
        let kinetic_change_j = end.kinetic_j - start.kinetic_j;
        let elastic_change_j = end.elastic_j - start.elastic_j;
        let dissipated_j = end.dissipated_j - start.dissipated_j;
        let residual = work_in_j - kinetic_change_j - elastic_change_j - dissipated_j;
        let scale = work_in_j.abs().max(kinetic_change_j.abs()).max(1e-30);
        EnergySummary {
            work_in_j,
            kinetic_change_j,
            elastic_change_j,
            dissipated_j,
            balance_error: residual / scale,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    pub duration_s: f64,
    pub wall_s: f64,
    pub rate_hz: f64,
    pub meshes: BTreeMap<String, MeshSummary>,
    pub phases: Vec<PhaseRecord>,
    pub shifts: Vec<ShiftRecord>,
    /// The launches, in time order.
    #[serde(default)]
    pub launches: Vec<LaunchRecord>,
    pub final_gear: u8,
    pub final_vehicle_speed_km_h: f64,
    pub energy: EnergySummary,
    /// For the rig: the window the mesh statistics cover.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub stats_window_s: Option<[f64; 2]>,
    /// A speed-trace driver's tracking of its trace.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub driver: Option<crate::driver_trace::DriverTracking>,
    /// The driveline's lowest modes in each gear (linearised; docs/model.md, "Modes").
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub modes: Vec<GearModes>,
}

impl RunSummary {
    /// Rattle impact energy of the run: Σ over the phases of [`PhaseRecord::rattle_energy_j`] (J).
    pub fn rattle_energy_j(&self) -> f64 {
        self.phases.iter().map(PhaseRecord::rattle_energy_j).sum()
    }
}

/// Each mesh's statistics over the whole run: `summary.json`'s `meshes`.
#[derive(Debug, Clone, Copy, Default)]
pub struct WholeRunMeshes([MeshStats; MESH_COUNT]);

impl WholeRunMeshes {
    /// Adds one tick of the plant's outputs.
    pub fn add(&mut self, o: &DriveLineOutputs) {
        for (s, m) in self.0.iter_mut().zip(&o.mesh) {
            s.add(m);
        }
    }

    /// The summaries by mesh name, over `duration_s` of run.
    pub fn summary(&self, duration_s: f64) -> BTreeMap<String, MeshSummary> {
        self.0
            .iter()
            .zip(MESH_NAMES)
            .map(|(s, name)| (name.to_string(), s.summary(duration_s)))
            .collect()
    }
}

/// The lowest modes of the driveline running in one gear.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GearModes {
    pub gear: u8,
    pub modes: Vec<Mode>,
}

/// How many modes per gear `summary.json` lists (the first is the shuffle with a compliant axle).
const MODES_PER_GEAR: usize = 4;

/// The lowest modes in gears 1..=6 of a scenario's driveline (none for the rig): they depend
/// on the parameters only.
pub fn scenario_modes(scenario: &dct_scenario::Scenario) -> Vec<GearModes> {
    match &scenario.plant {
        dct_scenario::PlantSpec::DriveLine {
            params, initial, ..
        } => driveline_modes(&DriveLine::new(params, initial)),
        dct_scenario::PlantSpec::Rig { .. } => Vec::new(),
    }
}

/// The plant's lowest modes in gears 1..=6.
pub fn driveline_modes(plant: &DriveLine) -> Vec<GearModes> {
    (1..=6)
        .map(|gear| GearModes {
            gear,
            modes: plant
                .modes_in_gear(gear)
                .into_iter()
                .take(MODES_PER_GEAR)
                .collect(),
        })
        .collect()
}
