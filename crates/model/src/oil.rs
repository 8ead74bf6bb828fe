//! The transmission fluid: dynamic viscosity from temperature by Walther's equation (ASTM D341)
//! through the fluid's two data-sheet viscosities, and the density's thermal expansion.

use crate::params::OilParams;

/// Kelvin at 0 °C.
const KELVIN: f64 = 273.15;

/// `W(ν) = log10 log10(ν + 0.7)`, ν in mm²/s: linear in log10 T (ASTM D341).
fn walther(nu_mm2_s: f64) -> f64 {
    (nu_mm2_s + 0.7).log10().log10()
}

/// Kinematic viscosity (mm²/s) at `temperature_c`, on the ASTM D341 line through the fluid's
/// 40 °C and 100 °C values.
pub fn kinematic_viscosity_mm2_s(p: &OilParams, temperature_c: f64) -> f64 {
    let (t40, t100) = ((40.0 + KELVIN).log10(), (100.0 + KELVIN).log10());
    let (w40, w100) = (
        walther(p.kinematic_viscosity_40c_mm2_s),
        walther(p.kinematic_viscosity_100c_mm2_s),
    );
    let slope = (w40 - w100) / (t100 - t40);
    let w = w40 - slope * ((temperature_c + KELVIN).log10() - t40);
    10f64.powf(10f64.powf(w)) - 0.7
}

/// Dynamic viscosity (Pa s) at `temperature_c`: `ρ(T) ν(T)`.
pub fn dynamic_viscosity_pa_s(p: &OilParams, temperature_c: f64) -> f64 {
    let density = p.density_15c_kg_m3 * (1.0 - p.thermal_expansion_per_k * (temperature_c - 15.0));
    density * kinematic_viscosity_mm2_s(p, temperature_c) * 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fluid() -> OilParams {
        OilParams {
            temperature_c: 50.0,
            kinematic_viscosity_40c_mm2_s: 35.0,
            kinematic_viscosity_100c_mm2_s: 7.0,
            density_15c_kg_m3: 850.0,
            thermal_expansion_per_k: 6.5e-4,
        }
    }

    #[test]
    fn walther_line_passes_the_data_sheet_points_and_thickens_when_cold() {
        let p = fluid();
        assert!((kinematic_viscosity_mm2_s(&p, 40.0) - 35.0).abs() < 1e-9);
        assert!((kinematic_viscosity_mm2_s(&p, 100.0) - 7.0).abs() < 1e-9);
        let cold = dynamic_viscosity_pa_s(&p, 0.0);
        let warm = dynamic_viscosity_pa_s(&p, 50.7);
        let hot = dynamic_viscosity_pa_s(&p, 90.0);
        assert!(
            (warm - 0.02).abs() < 2e-4,
            "0.02 Pa s near 50.7 degC: {warm}"
        );
        assert!(
            cold > 10.0 * warm && hot < 0.4 * warm,
            "{cold} {warm} {hot}"
        );
    }
}
