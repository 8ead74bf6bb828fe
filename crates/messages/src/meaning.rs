//! What the bench and the TCU take the DBC's physical values to mean, written once for
//! both ends: SI units for the signals the DBC carries in rpm, %, km/h and bar, and gear
//! numbers for the gear value table.

use std::f64::consts::PI;

use crate::generated::{BenchDriver, Gear};

/// rad/s per rpm.
pub const RAD_S_PER_RPM: f64 = PI / 30.0;
/// m/s per km/h.
pub const M_S_PER_KM_H: f64 = 1.0 / 3.6;

pub fn rpm_from_rad_s(w_rad_s: f64) -> f64 {
    w_rad_s / RAD_S_PER_RPM
}

pub fn rad_s_from_rpm(rpm: f64) -> f64 {
    rpm * RAD_S_PER_RPM
}

/// A fraction 0..1 (pedal) as %.
pub fn pct_from_fraction(fraction: f64) -> f64 {
    fraction * 100.0
}

pub fn fraction_from_pct(pct: f64) -> f64 {
    pct / 100.0
}

pub fn km_h_from_m_s(v_m_s: f64) -> f64 {
    v_m_s / M_S_PER_KM_H
}

pub fn m_s_from_km_h(v_km_h: f64) -> f64 {
    v_km_h * M_S_PER_KM_H
}

/// Brake pressure for full pedal: the DBC maximum of `BrakePressure`, bar.
pub const FULL_BRAKE_BAR: f64 = BenchDriver::BRAKE_PRESSURE.layout.max;

/// The brake pedal (0..1) as `BrakePressure`, bar.
pub fn bar_from_brake(brake: f64) -> f64 {
    brake * FULL_BRAKE_BAR
}

/// `BrakePressure` as the brake pedal 0..1.
pub fn brake_from_bar(bar: f64) -> f64 {
    if FULL_BRAKE_BAR > 0.0 {
        bar / FULL_BRAKE_BAR
    } else {
        0.0
    }
}

impl Gear {
    /// The gear numbered `n` (1..=6); `Neutral` for 0 and for a number the table lacks.
    pub fn from_number(n: u8) -> Self {
        match n {
            1 => Gear::Gear1,
            2 => Gear::Gear2,
            3 => Gear::Gear3,
            4 => Gear::Gear4,
            5 => Gear::Gear5,
            6 => Gear::Gear6,
            _ => Gear::Neutral,
        }
    }

    /// The gear's number, 0 for neutral.
    pub fn number(self) -> u8 {
        match self {
            Gear::Neutral => 0,
            Gear::Gear1 => 1,
            Gear::Gear2 => 2,
            Gear::Gear3 => 3,
            Gear::Gear4 => 4,
            Gear::Gear5 => 5,
            Gear::Gear6 => 6,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_invert_each_other() {
        assert!((rad_s_from_rpm(rpm_from_rad_s(123.4)) - 123.4).abs() < 1e-12);
        assert!((rad_s_from_rpm(3000.0) - 314.159_265_358_979).abs() < 1e-9);
        assert_eq!(km_h_from_m_s(10.0), 36.0);
        assert!((m_s_from_km_h(36.0) - 10.0).abs() < 1e-12);
        assert_eq!(pct_from_fraction(0.3), 30.0);
        assert_eq!(fraction_from_pct(30.0), 0.3);
        assert_eq!(FULL_BRAKE_BAR, 120.0);
        assert_eq!(brake_from_bar(bar_from_brake(0.5)), 0.5);
        for n in 0..=6 {
            assert_eq!(Gear::from_number(n).number(), n);
        }
        assert_eq!(Gear::from_number(9), Gear::Neutral);
    }
}
