//! Lumped-parameter formulas every element shares: the reduced inertia (or mass) of two bodies,
//! the damper of a spring for a damping ratio, and the torsional spring-damper itself.

/// Reduced inertia (or mass) `a b / (a + b)` of two bodies coupled by a spring. A body of
/// infinite inertia (a driven one, the rig's pinion) leaves the other one alone.
#[inline]
pub fn reduced(a: f64, b: f64) -> f64 {
    if a.is_infinite() {
        b
    } else if b.is_infinite() {
        a
    } else {
        a * b / (a + b)
    }
}

/// Damper `2 ζ sqrt(k m)` (N m s/rad or N s/m) that gives a spring `k` on a reduced inertia or
/// mass `m` the damping ratio `ζ`.
#[inline]
pub fn damping_for_ratio(zeta: f64, k: f64, m: f64) -> f64 {
    2.0 * zeta * (k * m).sqrt()
}

/// A torsional spring-damper between bodies `a` and `b`; its torque acts `−t` on `a`, `+t` on `b`.
#[derive(Debug, Clone, Copy)]
pub struct TorsionSpring {
    pub a: usize,
    pub b: usize,
    pub k_n_m_rad: f64,
    pub c_n_m_s_rad: f64,
}

impl TorsionSpring {
    /// A spring of stiffness `k` whose damper gives ratio `zeta` on the two bodies' reduced
    /// inertia.
    pub fn with_ratio(a: usize, b: usize, k: f64, zeta: f64, inertia: &[f64]) -> TorsionSpring {
        TorsionSpring {
            a,
            b,
            k_n_m_rad: k,
            c_n_m_s_rad: damping_for_ratio(zeta, k, reduced(inertia[a], inertia[b])),
        }
    }

    /// Spring and damper torque (N m) at twist `theta[a] − theta[b] − reference_rad`.
    #[inline]
    pub fn torques_nm(&self, theta: &[f64], omega: &[f64], reference_rad: f64) -> (f64, f64) {
        let damper = self.c_n_m_s_rad * (omega[self.a] - omega[self.b]);
        let spring = self.k_n_m_rad * (theta[self.a] - theta[self.b] - reference_rad);
        (spring, damper)
    }

    /// Elastic energy (J) at twist `theta[a] − theta[b] − reference_rad`.
    #[inline]
    pub fn energy_j(&self, theta: &[f64], reference_rad: f64) -> f64 {
        let d = theta[self.a] - theta[self.b] - reference_rad;
        0.5 * self.k_n_m_rad * d * d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduced_inertia_and_damper() {
        assert!((reduced(2.0, 2.0) - 1.0).abs() < 1e-15);
        assert_eq!(reduced(f64::INFINITY, 3.0), 3.0);
        assert_eq!(reduced(3.0, f64::INFINITY), 3.0);
        // ζ = 1 on k = 4, m = 1: c = 2 sqrt(4) = 4.
        assert!((damping_for_ratio(1.0, 4.0, 1.0) - 4.0).abs() < 1e-15);
        let s = TorsionSpring::with_ratio(0, 1, 100.0, 0.5, &[2.0, 2.0]);
        assert!((s.c_n_m_s_rad - 10.0).abs() < 1e-12);
        let (spring, damper) = s.torques_nm(&[0.02, 0.0], &[1.0, 0.0], 0.01);
        assert!((spring - 1.0).abs() < 1e-12 && (damper - 10.0).abs() < 1e-12);
        assert!((s.energy_j(&[0.02, 0.0], 0.01) - 0.005).abs() < 1e-15);
    }
}
