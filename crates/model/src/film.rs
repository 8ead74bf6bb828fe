//! The oil squeeze film between teeth apart (paper eq. 28-29 as corrected in docs/model.md):
//! its damping coefficient `S(h)` at a film thickness `h`, tabulated.
//!
//! `S(h) = 3 μ Z R^1.5 G / h^1.5` with the bracket
//! `G = a (a² − R h) √(R h) / (a² + R h)² + atan(a / √(R h))`.
//! The plant needs `S` for every mesh whose teeth are apart, every substep: the `atan`, two
//! square roots and two divisions were a fifth of a lockstep case. `G` is smooth in `√h`, so
//! it is tabulated on `√h` from the minimum film to the whole backlash, with its exact slope
//! (cubic Hermite): one square root, a lookup and one division per call, within 1e-9 of the
//! formula (tested). Outside the table the formula itself is used.

/// Bracket `G` of eq. 29 at film thickness `h_m` (dimensionless).
fn bracket(a_m: f64, r_m: f64, h_m: f64) -> f64 {
    let rh = r_m * h_m;
    let sqrt_rh = rh.sqrt();
    let a2_rh = a_m * a_m + rh;
    a_m * (a_m * a_m - rh) * sqrt_rh / (a2_rh * a2_rh) + (a_m / sqrt_rh).atan()
}

/// `dG/d√h` (1/√m): with `s = √(R h)`, `dG/ds = −8 a³ s² / (a² + s²)³`.
fn bracket_slope(a_m: f64, r_m: f64, sqrt_h: f64) -> f64 {
    let s = r_m.sqrt() * sqrt_h;
    let a2_s2 = a_m * a_m + s * s;
    -8.0 * a_m.powi(3) * s * s / (a2_s2 * a2_s2 * a2_s2) * r_m.sqrt()
}

/// One mesh's squeeze film: geometry, oil and the table of `G` over `√h`.
#[derive(Debug, Clone)]
pub struct SqueezeFilm {
    /// `3 μ Z R^1.5` of eq. 29 (N s m^0.5: `S = factor G / h^1.5` in N s/m).
    factor: f64,
    /// Reduced radius of curvature of the flanks, `R` (m).
    reduced_radius_m: f64,
    /// Semi-length `a` of the film along the flank (m); 0: dry teeth.
    semi_length_m: f64,
    /// The film never gets thinner than this (composite roughness, m).
    min_film_m: f64,
    /// `√h` of the table's first entry (√m).
    sqrt_h_first: f64,
    /// Entries per √m.
    per_sqrt_m: f64,
    /// `G` at each entry.
    bracket: Vec<f64>,
    /// `dG/d√h` at each entry times the spacing: the Hermite tangents.
    tangent: Vec<f64>,
}

impl SqueezeFilm {
    /// The film of a mesh with flank radius `reduced_radius_m`, film semi-length
    /// `semi_length_m`, oil of dynamic viscosity `viscosity_pa_s` over a face of `face_width_m`,
    /// tabulated with `cells` cells from `min_film_m` to `max_film_m` (the whole backlash).
    pub fn new(
        reduced_radius_m: f64,
        semi_length_m: f64,
        viscosity_pa_s: f64,
        face_width_m: f64,
        min_film_m: f64,
        max_film_m: f64,
        cells: usize,
    ) -> SqueezeFilm {
        let (first, last) = (min_film_m.sqrt(), max_film_m.max(min_film_m).sqrt());
        let cells = cells.max(1);
        let spacing = (last - first) / cells as f64;
        let at = |i: usize| first + i as f64 * spacing;
        let (a, r) = (semi_length_m, reduced_radius_m);
        SqueezeFilm {
            factor: 3.0 * viscosity_pa_s * face_width_m * reduced_radius_m.powf(1.5),
            reduced_radius_m,
            semi_length_m,
            min_film_m,
            sqrt_h_first: first,
            per_sqrt_m: if spacing > 0.0 { 1.0 / spacing } else { 0.0 },
            bracket: (0..=cells).map(|i| bracket(a, r, at(i) * at(i))).collect(),
            tangent: (0..=cells)
                .map(|i| bracket_slope(a, r, at(i)) * spacing)
                .collect(),
        }
    }

    /// The film at a gap of `h_m`: never thinner than the flanks' roughness allows (m).
    #[inline]
    fn film_m(&self, h_m: f64) -> f64 {
        h_m.max(self.min_film_m)
    }

    /// Damping coefficient `S` (N s/m) at film thickness `h_m`, by the formula itself.
    pub fn coefficient_exact(&self, h_m: f64) -> f64 {
        let h = self.film_m(h_m);
        self.factor * bracket(self.semi_length_m, self.reduced_radius_m, h) / (h * h.sqrt())
    }

    /// Damping coefficient `S` (N s/m) at film thickness `h_m` (clamped to the minimum film),
    /// from the table.
    #[inline]
    pub fn coefficient(&self, h_m: f64) -> f64 {
        let (numerator, denominator) = self.coefficient_ratio(h_m);
        numerator / denominator
    }

    /// `S` as a ratio, `(3 μ Z R^1.5 G, h^1.5)`: the implicit step folds the division into its
    /// own (one division per mesh and substep instead of three).
    #[inline]
    pub fn coefficient_ratio(&self, h_m: f64) -> (f64, f64) {
        let h = self.film_m(h_m);
        let sqrt_h = h.sqrt();
        let pos = (sqrt_h - self.sqrt_h_first) * self.per_sqrt_m;
        let i = pos as usize;
        // A NaN position fails the first test: the formula then says what it says.
        let g = if pos >= 0.0 && i + 1 < self.bracket.len() {
            let u = pos - i as f64;
            let (g0, g1) = (self.bracket[i], self.bracket[i + 1]);
            let (m0, m1) = (self.tangent[i], self.tangent[i + 1]);
            let v = 1.0 - u;
            v * v * ((1.0 + 2.0 * u) * g0 + u * m0) + u * u * ((3.0 - 2.0 * u) * g1 - v * m1)
        } else {
            bracket(self.semi_length_m, self.reduced_radius_m, h)
        };
        (self.factor * g, h * sqrt_h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's gear 1 film: R from its pitch radii at 20 degrees, full meatus, 0.02 Pa s.
    fn gear_one() -> SqueezeFilm {
        let (r1, r2) = (
            13.24e-3 * 20f64.to_radians().sin(),
            51.76e-3 * 20f64.to_radians().sin(),
        );
        SqueezeFilm::new(
            2.0 * r1 * r2 / (r1 + r2),
            2e-3,
            0.02,
            15e-3,
            0.4e-6,
            80e-6,
            256,
        )
    }

    #[test]
    fn the_slope_is_the_derivative_of_the_bracket() {
        let (a, r) = (2e-3, 7.2e-3);
        for t in [1e-3, 3e-3, 6e-3, 8.9e-3] {
            let d = 1e-7;
            let numeric =
                (bracket(a, r, (t + d) * (t + d)) - bracket(a, r, (t - d) * (t - d))) / (2.0 * d);
            let exact = bracket_slope(a, r, t);
            assert!(
                (numeric - exact).abs() < 1e-6 * exact.abs(),
                "at sqrt h {t}: {numeric} against {exact}"
            );
        }
    }

    #[test]
    fn the_table_matches_the_formula_over_the_whole_backlash() {
        for (r, a) in [
            (7.2e-3, 2e-3),
            (12e-3, 2e-3),
            (3e-3, 0.25e-3),
            (20e-3, 4e-3),
        ] {
            let film = SqueezeFilm::new(r, a, 0.02, 15e-3, 0.4e-6, 80e-6, 256);
            let mut worst: f64 = 0.0;
            for j in 0..=10_000 {
                let h = 0.4e-6 + (80e-6 - 0.4e-6) * (f64::from(j) / 1e4).powi(3);
                let (table, exact) = (film.coefficient(h), film.coefficient_exact(h));
                worst = worst.max((table - exact).abs() / exact);
            }
            assert!(worst < 1e-9, "R {r} a {a}: worst relative error {worst:e}");
        }
    }

    #[test]
    fn outside_the_table_the_formula_holds_and_thin_films_clamp() {
        let film = gear_one();
        for h in [1e-4, 1.0] {
            assert_eq!(film.coefficient(h), film.coefficient_exact(h), "at {h}");
        }
        let (end, end_exact) = (film.coefficient(80e-6), film.coefficient_exact(80e-6));
        assert!(
            (end - end_exact).abs() < 1e-10 * end_exact,
            "{end} {end_exact}"
        );
        assert_eq!(film.coefficient(0.0), film.coefficient(0.4e-6));
        assert_eq!(film.coefficient(-1.0), film.coefficient_exact(0.4e-6));
        // Magnitude check by hand for gear 1 at h = h_min (see docs/model.md): about 3.4e3 N s/m.
        let at_min = film.coefficient(0.4e-6);
        assert!((2.5e3..4.5e3).contains(&at_min), "S(h_min) = {at_min}");
    }

    #[test]
    fn dry_teeth_have_no_film() {
        let film = SqueezeFilm::new(7.2e-3, 0.0, 0.02, 15e-3, 0.4e-6, 80e-6, 256);
        assert_eq!(film.coefficient(10e-6), 0.0);
        assert_eq!(film.coefficient_exact(10e-6), 0.0);
    }
}
