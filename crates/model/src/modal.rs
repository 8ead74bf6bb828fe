//! Modes of a linear, lightly damped torsional system `M q'' + C q' + K q = 0` with diagonal
//! `M`: natural frequencies from the symmetric eigen-problem of `M^-1/2 K M^-1/2` (nalgebra), and
//! each mode's damping ratio `ζ = φᵀ C φ / (2 ω)` on the mass-normalised shape `φ` (the usual
//! approximation that neglects the coupling of modes by non-proportional damping).

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// One mode of vibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    /// The bodies with the largest share of the mode's kinetic energy, largest first.
    pub dominant_bodies: Vec<String>,
}

/// Modes above `min_hz` (rigid-body modes sit at 0), lowest first. `mass[i]` is the inertia of
/// degree of freedom `i`, `names[i]` its name.
pub fn modes(
    mass: &[f64],
    stiffness: &DMatrix<f64>,
    damping: &DMatrix<f64>,
    names: &[String],
    min_hz: f64,
) -> Vec<Mode> {
    let n = mass.len();
    let inv_sqrt = DVector::from_iterator(n, mass.iter().map(|m| 1.0 / m.sqrt()));
    let scale = DMatrix::from_diagonal(&inv_sqrt);
    let k = &scale * stiffness * &scale;
    let eig = SymmetricEigen::new(k);
    let mut out: Vec<Mode> = (0..n)
        .filter_map(|j| {
            let lambda = eig.eigenvalues[j];
            let omega = lambda.max(0.0).sqrt();
            let hz = omega / (2.0 * std::f64::consts::PI);
            if hz <= min_hz {
                return None;
            }
            // Mass-normalised shape in the physical coordinates.
            let phi = scale.clone() * eig.eigenvectors.column(j);
            let modal_c = (phi.transpose() * damping * &phi)[(0, 0)];
            let energy: Vec<f64> = (0..n).map(|i| mass[i] * phi[i] * phi[i]).collect();
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| energy[b].total_cmp(&energy[a]));
            Some(Mode {
                frequency_hz: hz,
                damping_ratio: modal_c / (2.0 * omega),
                dominant_bodies: order.iter().take(2).map(|&i| names[i].clone()).collect(),
            })
        })
        .collect();
    out.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_masses_on_a_spring_damper() {
        // m1 = 1, m2 = 3, k = 300, c = 2: ω² = k (1/m1 + 1/m2) = 400, ζ = c / (2 sqrt(k m_eq)).
        let k = DMatrix::from_row_slice(2, 2, &[300.0, -300.0, -300.0, 300.0]);
        let c = DMatrix::from_row_slice(2, 2, &[2.0, -2.0, -2.0, 2.0]);
        let names = vec!["a".to_string(), "b".to_string()];
        let m = modes(&[1.0, 3.0], &k, &c, &names, 0.01);
        assert_eq!(m.len(), 1, "the rigid-body mode is left out");
        assert!((m[0].frequency_hz - 20.0 / (2.0 * std::f64::consts::PI)).abs() < 1e-9);
        let zeta = 2.0 / (2.0 * (300.0f64 * 0.75).sqrt());
        assert!((m[0].damping_ratio - zeta).abs() < 1e-12);
        assert_eq!(m[0].dominant_bodies[0], "a");
    }
}
