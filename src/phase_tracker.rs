//! Phases and shifts of a run, tick by tick: the rattle map's rows (mesh statistics per TCU
//! phase, with the rattle index) and the shift records. Lockstep, real-time and replay runs
//! feed it the same way: one call per tick with the TCU's outputs and the plant's.

use crate::quality::BandRms;
use crate::shift_tracker::ShiftTracker;
use crate::summary::{LaunchRecord, PhaseRecord, ShiftRecord};
use dct_model::driveline::{CL1, CL2, MESH_COUNT, MESH_NAMES};
use dct_model::rattle::{MeshStats, RattleThresholds};
use dct_model::DriveLineOutputs;
use dct_scenario::QualitySettings;
use dct_tcu::controller::shaft_of;
use dct_tcu::{ShiftPhase, TcuOutputs};

/// Cuts a run into phases of constant (TCU phase, gear, target gear, target's dog engaged) and
/// keeps per-phase mesh statistics; also tracks shifts. The TCU's pre-selection is cut in two on
/// the plant's synchroniser feedback: "synchronising N" while the fork travels and the cone
/// slips (N's dog not engaged), "preselect N" once N is engaged and the TCU waits for the
/// crossing (the paper's Fig. 5 "2nd gear pre-selected"). The cut uses the feedback of the
/// previous tick, the one the lockstep TCU decided on, so a crossing that starts as soon as
/// the dog engages leaves no one-tick "preselect" behind.
pub struct PhaseTracker {
    current: Option<(PhaseKey, f64)>,
    /// Gear engaged on each shaft at the previous tick (None before the first).
    engaged_before: Option<[u8; 2]>,
    stats: [MeshStats; MESH_COUNT],
    /// Zero-phase band RMS of the odd and even input shaft's speed in this phase.
    oscillation: [BandRms; 2],
    phases: Vec<PhaseRecord>,
    shifts: ShiftTracker,
    thresholds: RattleThresholds,
    window_ticks: u64,
    equivalent_mass_kg: [f64; MESH_COUNT],
}

/// What a run's tracker gives at its end.
pub struct Tracked {
    pub phases: Vec<PhaseRecord>,
    pub shifts: Vec<ShiftRecord>,
    pub launches: Vec<LaunchRecord>,
}

/// (TCU phase, gear, target gear, synchronising): what a phase is made of.
type PhaseKey = (ShiftPhase, u8, u8, bool);

/// Kind of the pre-selection part before the target gear's dog engages.
pub const SYNCHRONISING: &str = "synchronising";

fn phase_kind(phase: ShiftPhase, synchronising: bool) -> &'static str {
    if phase == ShiftPhase::Preselect && synchronising {
        SYNCHRONISING
    } else {
        phase.name()
    }
}

fn phase_name(phase: ShiftPhase, gear: u8, target: u8, synchronising: bool) -> String {
    match phase {
        ShiftPhase::Preselect if synchronising => format!("{SYNCHRONISING} {target}"),
        ShiftPhase::Preselect => format!("preselect {target}"),
        ShiftPhase::Crossing | ShiftPhase::Inertia => format!("{} {gear}-{target}", phase.name()),
        _ => format!("{} {gear}", phase.name()),
    }
}

impl PhaseTracker {
    /// `equivalent_mass_kg`: each pair's equivalent mass, for the rattle index (impact
    /// power) of each phase: without it every phase's `rattle_index_w` would be 0.
    /// `quality`: the oscillation band and the shift-quality filters (`[quality]`).
    pub fn new(
        thresholds: RattleThresholds,
        quality: QualitySettings,
        dt_s: f64,
        equivalent_mass_kg: [f64; MESH_COUNT],
    ) -> PhaseTracker {
        let window_ticks = ((thresholds.rattle_window_s / dt_s).round() as u64).max(1);
        let band = quality.oscillation_band_hz;
        PhaseTracker {
            window_ticks,
            current: None,
            engaged_before: None,
            stats: [MeshStats::with_window(window_ticks); MESH_COUNT],
            oscillation: [BandRms::new(band, dt_s), BandRms::new(band, dt_s)],
            phases: Vec::new(),
            shifts: ShiftTracker::new(quality, dt_s),
            thresholds,
            equivalent_mass_kg,
        }
    }

    /// Closes the last phase at `t_end_s` and gives the phases, shifts and launches (those
    /// still under way are kept, marked not completed).
    pub fn finish(mut self, t_end_s: f64) -> Tracked {
        self.close_phase(t_end_s);
        let (shifts, launches) = self.shifts.finish(t_end_s);
        Tracked {
            phases: self.phases,
            shifts,
            launches,
        }
    }

    pub fn close_phase(&mut self, t1: f64) {
        if let Some(((phase, gear, target, synchronising), t0)) = self.current.take() {
            let mut rec = PhaseRecord::new(
                phase_name(phase, gear, target, synchronising),
                phase_kind(phase, synchronising),
                gear,
                target,
                t0,
                t1,
            );
            for (i, s) in self.stats.iter().enumerate() {
                let summary = s.summary(t1 - t0);
                rec.add_mesh(
                    MESH_NAMES[i],
                    &summary,
                    &self.thresholds,
                    self.equivalent_mass_kg[i],
                );
            }
            rec.odd_shaft_oscillation_rms_rad_s = self.oscillation[0].rms();
            rec.even_shaft_oscillation_rms_rad_s = self.oscillation[1].rms();
            self.phases.push(rec);
        }
        self.stats = [MeshStats::with_window(self.window_ticks); MESH_COUNT];
        self.oscillation.iter_mut().for_each(BandRms::reset);
    }

    /// One tick at simulated time `t` (s) of length `dt` (s): the TCU's outputs and the
    /// plant's.
    /// (`dt` is the tracker's tick, given at `new`; kept for the callers.)
    pub fn tick(&mut self, t: f64, _dt: f64, tcu: &TcuOutputs, o: &DriveLineOutputs) {
        self.cut_phase(t, tcu, o);
        for (i, s) in self.stats.iter_mut().enumerate() {
            s.add(&o.mesh[i]);
        }
        self.oscillation[0].push(o.speed_rad_s[CL1]);
        self.oscillation[1].push(o.speed_rad_s[CL2]);
        self.shifts.tick(t, tcu, o);
    }

    /// Closes the phase and opens the next when the phase key changed at `t`.
    fn cut_phase(&mut self, t: f64, tcu: &TcuOutputs, o: &DriveLineOutputs) {
        let target = tcu.target_gear;
        let engaged_now = o.synchro.map(|s| s.engaged_gear);
        let engaged = self.engaged_before.unwrap_or(engaged_now);
        self.engaged_before = Some(engaged_now);
        let synchronising = tcu.phase == ShiftPhase::Preselect
            && (1..=6).contains(&target)
            && engaged[shaft_of(target)] != target;
        let key = (tcu.phase, tcu.current_gear, target, synchronising);
        let changed = match self.current {
            Some((k, _)) => k != key,
            None => true,
        };
        if changed {
            self.close_phase(t);
            self.current = Some((key, t));
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    //! Hand-made ticks: the TCU's phase and the plant's synchroniser feedback decide the
    //! phases; impacts with known speeds and masses decide the rattle index. The 20 ms-trend
    //! oscillation is not tested here (its definition is being reworked).
    use super::*;
    use dct_model::mesh::Flank;

    const DT: f64 = 1e-4;

    fn thresholds() -> RattleThresholds {
        RattleThresholds {
            rattle_impacts_per_s: 50.0,
            loaded_contact_fraction: 0.9,
            rattle_min_impact_speed_m_s: 1e-4,
            loaded_min_force_n: 10.0,
            rattle_window_s: 0.02,
            rattle_persistence: 0.5,
        }
    }

    /// The TCU's outputs in `phase`, in `gear`, heading for `target`.
    pub(crate) fn tcu(phase: ShiftPhase, gear: u8, target: u8) -> TcuOutputs {
        TcuOutputs {
            phase,
            current_gear: gear,
            target_gear: target,
            ..TcuOutputs::default()
        }
    }

    fn plant(engaged: [u8; 2]) -> DriveLineOutputs {
        let mut o = DriveLineOutputs::default();
        o.synchro[0].engaged_gear = engaged[0];
        o.synchro[1].engaged_gear = engaged[1];
        o
    }

    fn tracker(masses: [f64; MESH_COUNT]) -> PhaseTracker {
        PhaseTracker::new(thresholds(), QualitySettings::default(), DT, masses)
    }

    /// Feeds `n` ticks from tick `k` on; returns the next tick.
    fn feed(t: &mut PhaseTracker, k: u64, n: u64, tcu: TcuOutputs, o: &DriveLineOutputs) -> u64 {
        for i in k..k + n {
            t.tick(i as f64 * DT, DT, &tcu, o);
        }
        k + n
    }

    #[test]
    fn phases_are_cut_where_the_tcu_phase_gear_or_dog_changes() {
        let mut t = tracker([1.0; MESH_COUNT]);
        let mut k = 0;
        k = feed(
            &mut t,
            k,
            100,
            tcu(ShiftPhase::Launch, 1, 1),
            &plant([1, 0]),
        );
        k = feed(
            &mut t,
            k,
            200,
            tcu(ShiftPhase::Running, 1, 1),
            &plant([1, 0]),
        );
        // Pre-selection of 2nd: the dog is not engaged for 150 ticks, then it is.
        k = feed(
            &mut t,
            k,
            150,
            tcu(ShiftPhase::Preselect, 1, 2),
            &plant([1, 0]),
        );
        k = feed(
            &mut t,
            k,
            100,
            tcu(ShiftPhase::Preselect, 1, 2),
            &plant([1, 2]),
        );
        k = feed(
            &mut t,
            k,
            50,
            tcu(ShiftPhase::Crossing, 1, 2),
            &plant([1, 2]),
        );
        k = feed(
            &mut t,
            k,
            80,
            tcu(ShiftPhase::Inertia, 1, 2),
            &plant([1, 2]),
        );
        k = feed(
            &mut t,
            k,
            120,
            tcu(ShiftPhase::Running, 2, 2),
            &plant([0, 2]),
        );
        let Tracked { phases, shifts, .. } = t.finish(k as f64 * DT);
        let got: Vec<(&str, &str, u64, u64)> = phases
            .iter()
            .map(|p| {
                (
                    p.name.as_str(),
                    p.kind.as_str(),
                    (p.t0_s / DT).round() as u64,
                    (p.t1_s / DT).round() as u64,
                )
            })
            .collect();
        // The synchroniser feedback is read one tick late (what the TCU decided on), so the
        // engaged dog shows from tick 451, not 450.
        assert_eq!(
            got,
            [
                ("launch 1", "launch", 0, 100),
                ("running 1", "running", 100, 300),
                ("synchronising 2", SYNCHRONISING, 300, 451),
                ("preselect 2", "preselect", 451, 550),
                ("crossing 1-2", "crossing", 550, 600),
                ("inertia 1-2", "inertia", 600, 680),
                ("running 2", "running", 680, 800),
            ]
        );
        assert_eq!(shifts.len(), 1, "{shifts:?}");
        let s = &shifts[0];
        assert_eq!((s.from, s.to), (1, 2));
        assert_eq!(
            ((s.t_start_s / DT).round(), (s.t_end_s / DT).round()),
            (300.0, 680.0),
            "a shift spans pre-selection, crossing and inertia"
        );
    }

    #[test]
    fn the_rattle_index_is_the_impact_power_of_the_rattling_meshes_with_their_masses() {
        let mut masses = [0.0; MESH_COUNT];
        masses[2] = 2.0; // g3
        masses[4] = 3.0; // g5 (quiet below)
        let mut t = tracker(masses);
        // g3: an impact at 0.01 m/s every 10th tick (100 per s, in every 20 ms window),
        // never held on a flank; g5: one impact in the whole phase.
        for k in 0..2000u64 {
            let mut o = plant([1, 0]);
            if k % 10 == 0 {
                let m = &mut o.mesh[2];
                m.impacts_drive = 1;
                m.impact_speed_sum_m_s = 0.01;
                m.impact_speed2_sum_m2_s2 = 1e-4;
                m.flank = Flank::Drive;
                m.substeps = 20;
                m.drive_contact_substeps = 1;
            }
            if k == 1000 {
                o.mesh[4].impacts_back = 1;
                o.mesh[4].impact_speed_sum_m_s = 0.05;
                o.mesh[4].impact_speed2_sum_m2_s2 = 2.5e-3;
            }
            t.tick(k as f64 * DT, DT, &tcu(ShiftPhase::Running, 1, 1), &o);
        }
        let phases = t.finish(2000.0 * DT).phases;
        let p = &phases[0];
        assert_eq!(p.rattling, ["g3"], "{p:?}");
        assert!(p.quiet.iter().any(|m| m == "g5"), "{p:?}");
        // 200 impacts of v^2 = 1e-4 in 0.2 s: 0.1 m^2/s^3; x 0.5 x 2 kg = 0.1 W. g5 does
        // not rattle, so its impact does not count.
        assert!(
            (p.rattle_index_w - 0.1).abs() < 1e-12,
            "{}",
            p.rattle_index_w
        );
        let mut without = tracker([0.0; MESH_COUNT]);
        let o = plant([1, 0]);
        feed(&mut without, 0, 10, tcu(ShiftPhase::Running, 1, 1), &o);
        assert_eq!(without.finish(10.0 * DT).phases[0].rattle_index_w, 0.0);
    }
}
