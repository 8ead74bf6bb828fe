//! Rattle metrics: per-tick mesh records (impacts are entries into contact, counted at substep
//! resolution) and their accumulation over a window (a shift phase, or the rig's window).

use crate::mesh::Flank;
use serde::{Deserialize, Serialize};

/// One mesh over one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct MeshTick {
    /// Relative displacement and velocity at the end of the tick (m, m/s).
    pub x_m: f64,
    pub xdot_m_s: f64,
    /// Mesh force at the end of the tick: contact, or squeeze film when apart (N).
    pub force_n: f64,
    pub flank: Flank,
    pub impacts_drive: u32,
    pub impacts_back: u32,
    pub impact_speed_sum_m_s: f64,
    /// Sum of squared impact speeds (m²/s²): with the pair's equivalent mass, impact energy.
    pub impact_speed2_sum_m2_s2: f64,
    pub max_impact_speed_m_s: f64,
    pub drive_contact_substeps: u32,
    pub back_contact_substeps: u32,
    pub substeps: u32,
    pub max_contact_force_n: f64,
}

impl MeshTick {
    /// Records the mesh force of a substep (N): the force at the end of the tick, and its peak.
    #[inline]
    pub fn record_force(&mut self, force_n: f64) {
        self.force_n = force_n;
        self.max_contact_force_n = self.max_contact_force_n.max(force_n.abs());
    }

    /// Records the state at the end of a substep; returns the flank now in contact.
    #[inline]
    pub fn record_substep(
        &mut self,
        before: Flank,
        x: f64,
        xdot: f64,
        half_backlash_m: f64,
        impact_speed_min_m_s: f64,
    ) -> Flank {
        let flank = Flank::at(x, half_backlash_m);
        if before == Flank::Free && flank != Flank::Free && xdot.abs() >= impact_speed_min_m_s {
            match flank {
                Flank::Drive => self.impacts_drive += 1,
                _ => self.impacts_back += 1,
            }
            self.impact_speed_sum_m_s += xdot.abs();
            self.impact_speed2_sum_m2_s2 += xdot * xdot;
            self.max_impact_speed_m_s = self.max_impact_speed_m_s.max(xdot.abs());
        }
        match flank {
            Flank::Drive => self.drive_contact_substeps += 1,
            Flank::Back => self.back_contact_substeps += 1,
            Flank::Free => {}
        }
        self.substeps += 1;
        self.x_m = x;
        self.xdot_m_s = xdot;
        self.flank = flank;
        flank
    }
}

/// Accumulates mesh ticks over a window.
#[derive(Debug, Clone, Copy, Default)]
pub struct MeshStats {
    ticks: u64,
    sum_x2: f64,
    sum_xdot2: f64,
    impacts_drive: u64,
    impacts_back: u64,
    impact_speed_sum: f64,
    impact_speed2_sum: f64,
    max_impact_speed: f64,
    drive_substeps: u64,
    back_substeps: u64,
    substeps: u64,
    max_force: f64,
    contact_ticks: u64,
    contact_force_sum: f64,
    /// Persistence: the window is cut into sub-windows of this many ticks (0: off).
    window_ticks: u64,
    ticks_in_window: u64,
    impacts_in_window: u64,
    windows: u64,
    active_windows: u64,
}

/// Rattle statistics of one mesh over a window, as `summary.json` gives them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshSummary {
    pub impacts: u64,
    pub impacts_drive: u64,
    pub impacts_back: u64,
    pub impacts_per_s: f64,
    pub rms_x_m: f64,
    pub rms_xdot_m_s: f64,
    pub mean_impact_speed_m_s: f64,
    pub max_impact_speed_m_s: f64,
    /// Share of substeps with either flank in contact.
    pub contact_fraction: f64,
    /// Share of substeps on the drive flank (back flank is the rest of contact_fraction).
    pub drive_contact_fraction: f64,
    pub back_contact_fraction: f64,
    pub max_contact_force_n: f64,
    /// Mean contact force over the ticks that end in contact (N).
    pub mean_contact_force_n: f64,
    /// Share of sub-windows with at least one impact (0 when not measured).
    pub rattle_persistence: f64,
    /// Σ impact speed² per second (m²/s³): times half the pair's equivalent mass, impact power.
    pub impact_speed2_per_s: f64,
}

impl MeshStats {
    /// Stats that also measure how persistent the impacts are, over sub-windows of `ticks`.
    pub fn with_window(ticks: u64) -> MeshStats {
        MeshStats {
            window_ticks: ticks,
            ..MeshStats::default()
        }
    }

    #[inline]
    pub fn add(&mut self, t: &MeshTick) {
        self.ticks += 1;
        if self.window_ticks > 0 {
            self.ticks_in_window += 1;
            self.impacts_in_window += u64::from(t.impacts_drive + t.impacts_back);
            if self.ticks_in_window >= self.window_ticks {
                self.windows += 1;
                self.active_windows += u64::from(self.impacts_in_window > 0);
                self.ticks_in_window = 0;
                self.impacts_in_window = 0;
            }
        }
        self.sum_x2 += t.x_m * t.x_m;
        self.sum_xdot2 += t.xdot_m_s * t.xdot_m_s;
        self.impacts_drive += u64::from(t.impacts_drive);
        self.impacts_back += u64::from(t.impacts_back);
        self.impact_speed_sum += t.impact_speed_sum_m_s;
        self.impact_speed2_sum += t.impact_speed2_sum_m2_s2;
        self.max_impact_speed = self.max_impact_speed.max(t.max_impact_speed_m_s);
        self.drive_substeps += u64::from(t.drive_contact_substeps);
        self.back_substeps += u64::from(t.back_contact_substeps);
        self.substeps += u64::from(t.substeps);
        self.max_force = self.max_force.max(t.max_contact_force_n);
        if t.flank != Flank::Free {
            self.contact_ticks += 1;
            self.contact_force_sum += t.force_n.abs();
        }
    }

    /// The window's summary; `duration_s` is the window's length.
    pub fn summary(&self, duration_s: f64) -> MeshSummary {
        let impacts = self.impacts_drive + self.impacts_back;
        let n = self.ticks.max(1) as f64;
        let subs = self.substeps.max(1) as f64;
        MeshSummary {
            impacts,
            impacts_drive: self.impacts_drive,
            impacts_back: self.impacts_back,
            impacts_per_s: if duration_s > 0.0 {
                impacts as f64 / duration_s
            } else {
                0.0
            },
            rms_x_m: (self.sum_x2 / n).sqrt(),
            rms_xdot_m_s: (self.sum_xdot2 / n).sqrt(),
            mean_impact_speed_m_s: if impacts > 0 {
                self.impact_speed_sum / impacts as f64
            } else {
                0.0
            },
            max_impact_speed_m_s: self.max_impact_speed,
            impact_speed2_per_s: if duration_s > 0.0 {
                self.impact_speed2_sum / duration_s
            } else {
                0.0
            },
            contact_fraction: (self.drive_substeps + self.back_substeps) as f64 / subs,
            drive_contact_fraction: self.drive_substeps as f64 / subs,
            back_contact_fraction: self.back_substeps as f64 / subs,
            max_contact_force_n: self.max_force,
            mean_contact_force_n: if self.contact_ticks > 0 {
                self.contact_force_sum / self.contact_ticks as f64
            } else {
                0.0
            },
            rattle_persistence: {
                // A partial last sub-window counts when it holds impacts or is at least half full.
                let partial = self.ticks_in_window > 0
                    && (self.impacts_in_window > 0
                        || 2 * self.ticks_in_window >= self.window_ticks);
                let windows = self.windows + u64::from(partial);
                let active = self.active_windows + u64::from(partial && self.impacts_in_window > 0);
                if windows > 0 {
                    active as f64 / windows as f64
                } else {
                    0.0
                }
            },
        }
    }
}

/// How a mesh behaves over a window (the paper's Figs. 4-7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshCondition {
    /// Teeth held on one flank: transmitting torque.
    Loaded,
    /// Repeated impacts across the backlash.
    Rattling,
    Quiet,
}

/// Thresholds of the classification (from the config).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RattleThresholds {
    /// At or above this many impacts per second a mesh rattles.
    pub rattle_impacts_per_s: f64,
    /// A mesh on one flank at least this share of the time with fewer impacts is loaded.
    pub loaded_contact_fraction: f64,
    /// Mean impact speed below which impacts are too soft to count as rattle (m/s).
    pub rattle_min_impact_speed_m_s: f64,
    /// A mesh held on a flank by less than this mean force (drag only) is quiet, not loaded (N).
    pub loaded_min_force_n: f64,
    /// Sub-window for persistence (s): rattle is impacts in most sub-windows, not one burst.
    pub rattle_window_s: f64,
    /// Share of sub-windows with impacts at or above which a mesh rattles.
    pub rattle_persistence: f64,
}

impl MeshSummary {
    pub fn classify(&self, t: &RattleThresholds) -> MeshCondition {
        let one_flank = self.drive_contact_fraction.max(self.back_contact_fraction);
        let carries = self.mean_contact_force_n >= t.loaded_min_force_n;
        let persistent = self.rattle_persistence >= t.rattle_persistence;
        if self.impacts_per_s >= t.rattle_impacts_per_s
            && self.mean_impact_speed_m_s >= t.rattle_min_impact_speed_m_s
            && persistent
        {
            if one_flank >= t.loaded_contact_fraction && carries {
                // Held on a flank and only bouncing on it: loaded.
                MeshCondition::Loaded
            } else {
                MeshCondition::Rattling
            }
        } else if one_flank >= t.loaded_contact_fraction && carries {
            MeshCondition::Loaded
        } else {
            MeshCondition::Quiet
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_into_contact_count_once_per_flank() {
        let b = 40e-6;
        let mut t = MeshTick::default();
        let mut f = Flank::Free;
        for x in [0.0, 30e-6, 41e-6, 42e-6, 10e-6, -41e-6, -39e-6, 41e-6] {
            f = t.record_substep(f, x, 0.01, b, 1e-4);
        }
        assert_eq!(t.impacts_drive, 2);
        assert_eq!(t.impacts_back, 1);
        assert_eq!(t.drive_contact_substeps, 3);
        let mut soft = MeshTick::default();
        soft.record_substep(Flank::Free, 41e-6, 1e-6, b, 1e-4);
        assert_eq!(soft.impacts_drive, 0, "a settling touch is no impact");
    }

    #[test]
    fn persistence_counts_sub_windows_with_impacts() {
        let mut st = MeshStats::with_window(10);
        let hit = MeshTick {
            impacts_drive: 1,
            ..MeshTick::default()
        };
        let idle = MeshTick::default();
        for k in 0..100 {
            st.add(if k < 30 && k % 10 == 0 { &hit } else { &idle });
        }
        assert!((st.summary(0.01).rattle_persistence - 0.3).abs() < 1e-12);
    }

    #[test]
    fn classification() {
        let th = RattleThresholds {
            rattle_impacts_per_s: 10.0,
            loaded_contact_fraction: 0.9,
            rattle_min_impact_speed_m_s: 1e-3,
            loaded_min_force_n: 20.0,
            rattle_window_s: 0.02,
            rattle_persistence: 0.5,
        };
        let mut s = MeshSummary {
            rattle_persistence: 0.8,
            impacts_per_s: 50.0,
            mean_impact_speed_m_s: 0.01,
            contact_fraction: 0.2,
            drive_contact_fraction: 0.1,
            back_contact_fraction: 0.1,
            ..Default::default()
        };
        assert_eq!(s.classify(&th), MeshCondition::Rattling);
        s.drive_contact_fraction = 0.95;
        s.mean_contact_force_n = 500.0;
        assert_eq!(s.classify(&th), MeshCondition::Loaded);
        s.mean_contact_force_n = 1.0;
        assert_eq!(
            s.classify(&th),
            MeshCondition::Rattling,
            "held by drag only: not loaded"
        );
        s.drive_contact_fraction = 0.1;
        s.rattle_persistence = 0.2;
        assert_eq!(
            s.classify(&th),
            MeshCondition::Quiet,
            "one burst of impacts is not rattle"
        );
        s.rattle_persistence = 0.8;
        s.impacts_per_s = 0.0;
        s.drive_contact_fraction = 0.0;
        assert_eq!(s.classify(&th), MeshCondition::Quiet);
    }
}
