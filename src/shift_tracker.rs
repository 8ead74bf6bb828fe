//! Shift and launch records of a run, tick by tick: one record per shift (each new pair of
//! gears, and each new crossing, starts its own whatever the phases around it), one per
//! launch, with the shaft-speed oscillation of the shift (zero-phase band RMS) and the shift
//! quality the passenger feels (jerk, dip, shuffle, VDV, slip).

use crate::quality::{BandRms, QualityWatch, VehicleFilters, VehicleTick};
use crate::summary::{LaunchRecord, ShiftRecord};
use dct_model::driveline::{CL1, CL2};
use dct_model::DriveLineOutputs;
use dct_scenario::QualitySettings;
use dct_tcu::controller::shaft_of;
use dct_tcu::{ShiftPhase, TcuOutputs};

/// A shift under way: what its record will say.
#[derive(Debug, Clone)]
struct OpenShift {
    from: u8,
    to: u8,
    t_start_s: f64,
    /// The crossing began (an inertia phase or a crossing was seen).
    crossed: bool,
    in_inertia: bool,
    oscillation: [BandRms; 2],
    output_before_nm: f64,
    output_min_nm: f64,
    slip_energy_j: f64,
    tie_up_nm: f64,
}

/// Where a watch's figures go when its shuffle window is over.
#[derive(Debug, Clone, Copy)]
enum Owner {
    Shift(usize),
    Launch(usize),
}

/// A launch under way.
#[derive(Debug, Clone, Copy)]
struct OpenLaunch {
    t_start_s: f64,
    slip_energy_j: f64,
}

/// The shift and launch half of the phase tracker.
pub struct ShiftTracker {
    settings: QualitySettings,
    dt_s: f64,
    vehicle: VehicleFilters,
    shifts: Vec<ShiftRecord>,
    launches: Vec<LaunchRecord>,
    open_shift: Option<(OpenShift, QualityWatch)>,
    open_launch: Option<(OpenLaunch, QualityWatch)>,
    /// Events that ended, their shuffle still watched.
    watching: Vec<(Owner, QualityWatch)>,
    /// Output torque through a 20 ms filter: the torque interruption's reference.
    output_trend_nm: f64,
}

/// Torque with which the two clutches fight each other: one drives the shaft while the other
/// brakes it (N m, 0 when they do not).
pub fn tie_up_nm(t1: f64, t2: f64) -> f64 {
    if t1 < 0.0 && t2 > 0.0 {
        (-t1).min(t2)
    } else if t2 < 0.0 && t1 > 0.0 {
        (-t2).min(t1)
    } else {
        0.0
    }
}

/// Time constant of the output-torque trend (s).
const OUTPUT_TREND_S: f64 = 0.02;

impl ShiftTracker {
    pub fn new(settings: QualitySettings, dt_s: f64) -> ShiftTracker {
        ShiftTracker {
            settings,
            dt_s,
            vehicle: VehicleFilters::new(&settings, dt_s),
            shifts: Vec::new(),
            launches: Vec::new(),
            open_shift: None,
            open_launch: None,
            watching: Vec::new(),
            output_trend_nm: 0.0,
        }
    }

    /// One tick at `t` (s): the TCU's outputs and the plant's.
    pub fn tick(&mut self, t: f64, tcu: &TcuOutputs, o: &DriveLineOutputs) {
        let v = self.vehicle.step(o.vehicle_acceleration_m_s2);
        let a = (self.dt_s / OUTPUT_TREND_S).min(1.0);
        self.output_trend_nm += a * (o.output_torque_nm - self.output_trend_nm);
        self.track_launch(t, &v, tcu, o);
        self.track_shift(t, &v, tcu, o);
        for (_, w) in self.watching.iter_mut() {
            w.tick(t, &v, false);
        }
        let done: Vec<usize> = (0..self.watching.len())
            .filter(|&i| self.watching[i].1.watched_enough())
            .collect();
        for i in done.into_iter().rev() {
            let (owner, w) = self.watching.swap_remove(i);
            self.store(owner, w);
        }
    }

    fn store(&mut self, owner: Owner, w: QualityWatch) {
        let q = w.finish();
        match owner {
            Owner::Shift(i) => self.shifts[i].quality = q,
            Owner::Launch(i) => self.launches[i].quality = q,
        }
    }

    /// A new event began: the shuffle watches of the earlier ones stop here.
    fn cut_watches(&mut self) {
        for (owner, w) in std::mem::take(&mut self.watching) {
            self.store(owner, w);
        }
    }

    fn oncoming_slipping(o: &DriveLineOutputs, gear: u8) -> bool {
        (1..=6).contains(&gear) && {
            let c = &o.clutch[shaft_of(gear)];
            c.clamp_force_n > 0.0 && !c.stuck
        }
    }

    fn track_launch(&mut self, t: f64, v: &VehicleTick, tcu: &TcuOutputs, o: &DriveLineOutputs) {
        let launching = tcu.phase == ShiftPhase::Launch;
        if launching && self.open_launch.is_none() {
            self.cut_watches();
            let w = QualityWatch::open(t, v, &self.settings, self.dt_s, true);
            let l = OpenLaunch {
                t_start_s: t,
                slip_energy_j: 0.0,
            };
            self.open_launch = Some((l, w));
        }
        if !launching {
            if let Some((l, w)) = self.open_launch.take() {
                self.end_launch(l, w, t, true);
            }
        }
        if let Some((l, w)) = self.open_launch.as_mut() {
            l.slip_energy_j += o.clutch[0].slip_energy_j + o.clutch[1].slip_energy_j;
            w.tick(t, v, Self::oncoming_slipping(o, tcu.target_gear));
        }
    }

    fn end_launch(&mut self, l: OpenLaunch, mut w: QualityWatch, t: f64, completed: bool) {
        self.launches.push(LaunchRecord {
            t_start_s: l.t_start_s,
            t_end_s: t,
            duration_s: t - l.t_start_s,
            completed,
            clutch_slip_energy_j: l.slip_energy_j,
            quality: Default::default(),
        });
        w.end_event(t);
        self.watching
            .push((Owner::Launch(self.launches.len() - 1), w));
    }

    fn track_shift(&mut self, t: f64, v: &VehicleTick, tcu: &TcuOutputs, o: &DriveLineOutputs) {
        let shifting = matches!(
            tcu.phase,
            ShiftPhase::Preselect | ShiftPhase::Crossing | ShiftPhase::Inertia
        );
        let key = (tcu.current_gear, tcu.target_gear);
        // The open shift ends: no longer shifting, another pair of gears, or a new crossing
        // after its inertia phase.
        let ends = self.open_shift.as_ref().map(|(sh, _)| {
            let recrossing = sh.in_inertia && tcu.phase == ShiftPhase::Crossing;
            !shifting || (sh.from, sh.to) != key || recrossing
        });
        if ends == Some(true) {
            if let Some((sh, w)) = self.open_shift.take() {
                // Completed when it crossed; a pre-selection given up for another shift did not.
                let completed = sh.crossed;
                self.end_shift(sh, w, t, completed);
            }
        }
        if shifting && self.open_shift.is_none() {
            self.cut_watches();
            let band = self.settings.oscillation_band_hz;
            let sh = OpenShift {
                from: key.0,
                to: key.1,
                t_start_s: t,
                crossed: false,
                in_inertia: false,
                oscillation: [BandRms::new(band, self.dt_s), BandRms::new(band, self.dt_s)],
                output_before_nm: self.output_trend_nm,
                output_min_nm: self.output_trend_nm,
                slip_energy_j: 0.0,
                tie_up_nm: 0.0,
            };
            let w = QualityWatch::open(t, v, &self.settings, self.dt_s, false);
            self.open_shift = Some((sh, w));
        }
        if let Some((sh, w)) = self.open_shift.as_mut() {
            sh.crossed |= matches!(tcu.phase, ShiftPhase::Crossing | ShiftPhase::Inertia);
            sh.in_inertia = tcu.phase == ShiftPhase::Inertia;
            sh.oscillation[0].push(o.speed_rad_s[CL1]);
            sh.oscillation[1].push(o.speed_rad_s[CL2]);
            sh.output_min_nm = sh.output_min_nm.min(self.output_trend_nm);
            sh.slip_energy_j += o.clutch[0].slip_energy_j + o.clutch[1].slip_energy_j;
            sh.tie_up_nm = sh
                .tie_up_nm
                .max(tie_up_nm(o.clutch[0].torque_nm, o.clutch[1].torque_nm));
            let slipping = sh.crossed && Self::oncoming_slipping(o, sh.to);
            w.tick(t, v, slipping);
        }
    }

    fn end_shift(&mut self, mut sh: OpenShift, mut w: QualityWatch, t: f64, completed: bool) {
        let odd = sh.oscillation[0].rms();
        let even = sh.oscillation[1].rms();
        let interruption = if sh.output_before_nm > 1.0 {
            (1.0 - sh.output_min_nm / sh.output_before_nm).max(0.0)
        } else {
            0.0
        };
        self.shifts.push(ShiftRecord {
            from: sh.from,
            to: sh.to,
            t_start_s: sh.t_start_s,
            t_end_s: t,
            duration_s: t - sh.t_start_s,
            completed,
            speed_oscillation_rms_rad_s: ((odd * odd + even * even) / 2.0).sqrt(),
            odd_shaft_oscillation_rms_rad_s: odd,
            even_shaft_oscillation_rms_rad_s: even,
            output_torque_before_nm: sh.output_before_nm,
            output_torque_min_nm: sh.output_min_nm,
            torque_interruption: interruption,
            clutch_slip_energy_j: sh.slip_energy_j,
            tie_up_nm: sh.tie_up_nm,
            quality: Default::default(),
        });
        w.end_event(t);
        self.watching.push((Owner::Shift(self.shifts.len() - 1), w));
    }

    /// The records at the end of the run (`t_end_s`): events still under way are kept,
    /// marked not completed; shuffle watches are cut at the run's end.
    pub fn finish(mut self, t_end_s: f64) -> (Vec<ShiftRecord>, Vec<LaunchRecord>) {
        if let Some((sh, w)) = self.open_shift.take() {
            self.end_shift(sh, w, t_end_s, false);
        }
        if let Some((l, w)) = self.open_launch.take() {
            self.end_launch(l, w, t_end_s, false);
        }
        self.cut_watches();
        (self.shifts, self.launches)
    }
}

#[cfg(test)]
#[path = "shift_tracker_tests.rs"]
mod tests;
