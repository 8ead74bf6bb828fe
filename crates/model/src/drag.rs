//! Drag on a gear wheel that spins free on its bearing (bearing and oil churning): a constant
//! part that fades out at standstill and a viscous part.

use crate::params::DragParams;

#[derive(Debug, Clone, Copy)]
pub struct Drag {
    constant_nm: f64,
    viscous_nm_s_rad: f64,
    fade_speed_rad_s: f64,
}

impl Drag {
    /// The drag with oil of dynamic viscosity `oil_viscosity_pa_s`: the viscous part scales with it.
    pub fn new(p: &DragParams, oil_viscosity_pa_s: f64) -> Drag {
        Drag {
            constant_nm: p.constant_nm,
            viscous_nm_s_rad: p.viscous_nm_s_rad_per_pa_s * oil_viscosity_pa_s,
            fade_speed_rad_s: p.fade_speed_rad_s,
        }
    }

    /// Drag torque (N m, opposing the motion) at wheel speed `omega_rad_s`.
    #[inline]
    pub fn torque_nm(&self, omega_rad_s: f64) -> f64 {
        let w = omega_rad_s;
        self.constant_nm * w / (w.abs() + self.fade_speed_rad_s) + self.viscous_nm_s_rad * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drag_opposes_motion_and_vanishes_at_standstill() {
        let d = Drag::new(
            &DragParams {
                constant_nm: 0.01,
                viscous_nm_s_rad_per_pa_s: 5e-4,
                fade_speed_rad_s: 0.5,
            },
            0.02,
        );
        assert_eq!(d.torque_nm(0.0), 0.0);
        assert!(d.torque_nm(100.0) > 0.0 && d.torque_nm(-100.0) < 0.0);
        assert!((d.torque_nm(1e6) - (0.01 + 10.0)).abs() < 1e-6);
    }
}
