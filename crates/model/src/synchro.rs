//! Synchronisers: per secondary shaft one sleeve and fork that the TCU commands with a target
//! gear and a fork force. The fork travels to the blocker ring; the cone then carries friction
//! torque `μ_c F R_c / sin α_c` while the speeds differ; once `|Δω|` falls below the blocker's
//! release speed the sleeve passes and the dog teeth lock, modelled as the paper's spring-damper
//! (eq. 11, 20) whose spring starts at the angle of engagement. Neutral releases it.

use crate::params::SynchroniserParams;
use serde::{Deserialize, Serialize};

/// What a shaft's synchroniser is doing, as its feedback reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SyncState {
    #[default]
    Neutral,
    /// Fork moving or cone slipping: not yet locked.
    Synchronising,
    Engaged,
    /// Releasing towards neutral.
    Releasing,
}

/// One shaft's sleeve: which gear it works on and where the fork is.
#[derive(Debug, Clone, Copy, Default)]
pub struct ShaftSynchro {
    pub state: SyncState,
    /// Gear the sleeve works on (0: none).
    pub gear: u8,
    pub fork_position_mm: f64,
    /// True while the fork presses the cone against the blocker ring.
    pub cone_active: bool,
    /// True while the dog teeth are locked.
    pub dog_locked: bool,
    /// Relative angle wheel − shaft when the dog teeth locked (rad).
    pub dog_reference_rad: f64,
    /// The last command named a gear not on this shaft: treated as neutral.
    pub command_rejected: bool,
    /// How long the speeds have been synchronous at the blocker (s).
    pub synchronous_s: f64,
}

impl ShaftSynchro {
    /// One substep of the fork and sleeve. `gears` are the gears on this shaft, `params` their
    /// synchronisers in the same order; `slip_rad_s(g)` and `angle_rad(g)` give the wheel − shaft
    /// speed and angle of gear `g`.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        target_gear: u8,
        fork_force_n: f64,
        gears: &[u8; 3],
        params: [&SynchroniserParams; 3],
        slip_rad_s: impl Fn(u8) -> f64,
        angle_rad: impl Fn(u8) -> f64,
        dt_s: f64,
    ) {
        let on_shaft = target_gear == 0 || gears.contains(&target_gear);
        self.command_rejected = !on_shaft;
        let target = if on_shaft { target_gear } else { 0 };
        let force = if fork_force_n.is_finite() {
            fork_force_n.max(0.0)
        } else {
            0.0
        };
        if self.gear == 0 {
            if target == 0 {
                self.state = SyncState::Neutral;
                self.cone_active = false;
                return;
            }
            self.gear = target;
        }
        let Some(slot) = gears.iter().position(|&g| g == self.gear) else {
            // Cannot happen: `gear` is only ever set from `gears`. Fall back to neutral.
            *self = ShaftSynchro::default();
            return;
        };
        let p = params[slot];
        let travel_mm = p.fork_speed_mm_s_per_n * force * dt_s;
        if target == self.gear {
            // Engage: move towards the blocker, wait there for synchronism, then lock.
            if !self.dog_locked {
                if self.fork_position_mm < p.blocker_position_mm {
                    self.fork_position_mm =
                        (self.fork_position_mm + travel_mm).min(p.blocker_position_mm);
                }
                let at_blocker = self.fork_position_mm >= p.blocker_position_mm;
                self.cone_active = at_blocker && force > 0.0;
                // The ring indexes only once the speeds have stayed synchronous for the dwell:
                // meanwhile the cone holds them together.
                if at_blocker && slip_rad_s(self.gear).abs() < p.blocker_release_speed_rad_s {
                    self.synchronous_s += dt_s;
                } else {
                    self.synchronous_s = 0.0;
                }
                if at_blocker && self.synchronous_s >= p.blocker_dwell_s {
                    self.dog_locked = true;
                    self.cone_active = false;
                    self.synchronous_s = 0.0;
                    self.dog_reference_rad = angle_rad(self.gear);
                }
                self.state = SyncState::Synchronising;
            } else {
                self.cone_active = false;
                self.fork_position_mm =
                    (self.fork_position_mm + travel_mm).min(p.engaged_position_mm);
                self.state = SyncState::Engaged;
            }
        } else {
            // Release (to neutral, or first out of this gear before another one).
            self.cone_active = false;
            self.fork_position_mm = (self.fork_position_mm - travel_mm).max(0.0);
            if self.fork_position_mm < p.blocker_position_mm {
                self.dog_locked = false;
            }
            self.state = SyncState::Releasing;
            if self.fork_position_mm <= 0.0 {
                *self = ShaftSynchro {
                    command_rejected: self.command_rejected,
                    ..ShaftSynchro::default()
                };
            }
        }
    }

    /// Gear locked to the shaft, 0 for none.
    pub fn engaged_gear(&self) -> u8 {
        if self.dog_locked {
            self.gear
        } else {
            0
        }
    }

    /// Starts the sleeve locked on a gear (initial conditions of a scenario).
    pub fn locked_on(gear: u8, engaged_position_mm: f64) -> ShaftSynchro {
        ShaftSynchro {
            state: SyncState::Engaged,
            gear,
            fork_position_mm: engaged_position_mm,
            cone_active: false,
            dog_locked: true,
            dog_reference_rad: 0.0,
            command_rejected: false,
            synchronous_s: 0.0,
        }
    }
}

/// Cone torque bound (N m) for a fork force (N).
#[inline]
pub fn cone_torque_bound_nm(p: &SynchroniserParams, fork_force_n: f64) -> f64 {
    p.cone_friction * fork_force_n.max(0.0) * p.cone_radius_m / p.cone_angle_deg.to_radians().sin()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> SynchroniserParams {
        SynchroniserParams {
            name: "s".into(),
            cone_friction: 0.1,
            cone_radius_m: 0.04,
            cone_angle_deg: 6.5,
            blocker_release_speed_rad_s: 1.0,
            blocker_dwell_s: 2e-3,
            dog_stiffness_n_m_rad: 1e5,
            dog_damping_ratio: 0.1,
            blocker_position_mm: 4.0,
            engaged_position_mm: 8.0,
            fork_speed_mm_s_per_n: 0.1,
        }
    }

    #[test]
    fn fork_moves_blocks_until_synchronous_then_locks_and_releases() {
        let p = params();
        let ps = [&p, &p, &p];
        let gears = [1, 3, 5];
        let mut s = ShaftSynchro::default();
        let mut slip = 50.0;
        let mut blocked_steps = 0;
        for _ in 0..10_000 {
            s.update(3, 500.0, &gears, ps, |_| slip, |_| 0.25, 1e-4);
            if s.cone_active {
                blocked_steps += 1;
                slip -= 0.1;
            }
            if s.dog_locked {
                break;
            }
        }
        assert!(
            blocked_steps > 0,
            "the blocker holds the sleeve while the speeds differ"
        );
        assert!(s.dog_locked && s.engaged_gear() == 3);
        assert_eq!(s.dog_reference_rad, 0.25);
        // Synchronous from the first step at the blocker: it still waits the 2 ms dwell.
        let mut s = ShaftSynchro::default();
        let mut steps_at_blocker = 0;
        for _ in 0..10_000 {
            s.update(3, 500.0, &gears, ps, |_| 0.0, |_| 0.0, 1e-4);
            if s.dog_locked {
                break;
            }
            steps_at_blocker += u32::from(s.cone_active);
        }
        assert!(s.dog_locked);
        assert!(
            (19..=21).contains(&steps_at_blocker),
            "locks after 2 ms of synchronous steps of 0.1 ms, not {steps_at_blocker}"
        );
        for _ in 0..10_000 {
            s.update(0, 500.0, &gears, ps, |_| 0.0, |_| 0.0, 1e-4);
        }
        assert_eq!(s.state, SyncState::Neutral);
        assert_eq!(s.engaged_gear(), 0);
    }

    #[test]
    fn a_gear_of_the_other_shaft_is_rejected_as_neutral() {
        let p = params();
        let mut s = ShaftSynchro::default();
        s.update(2, 500.0, &[1, 3, 5], [&p, &p, &p], |_| 0.0, |_| 0.0, 1e-4);
        assert!(s.command_rejected);
        assert_eq!(s.state, SyncState::Neutral);
    }

    #[test]
    fn cone_torque_follows_fork_force() {
        let p = params();
        let t = cone_torque_bound_nm(&p, 1000.0);
        assert!((t - 0.1 * 1000.0 * 0.04 / 6.5f64.to_radians().sin()).abs() < 1e-9);
        assert_eq!(cone_torque_bound_nm(&p, -5.0), 0.0);
    }
}
