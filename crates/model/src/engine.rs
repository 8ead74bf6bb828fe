//! Four-cylinder four-stroke engine built from a pressure cycle (docs/model.md, "Engine"), and the
//! simple engine controller that sets its load.
//!
//! Per cylinder: a polytropic compression/expansion with a Wiebe heat release, integrated once
//! at build over the crank angle. With a constant exponent the pressure is linear in the heat
//! released, so `p = p_motored + load · p_combustion` and the whole engine reduces to two gas
//! torque tables plus a reciprocating-inertia table, each periodic over 180° of crank because the
//! four cylinders fire 180° apart (orders 2, 4, 6 dominate).

use crate::params::{EngineControllerParams, EngineParams};
use std::f64::consts::PI;

/// Precomputed engine: torque from crank angle, speed and load.
#[derive(Debug, Clone)]
pub struct Engine {
    /// Gas torque of all cylinders without combustion (N m), over one 180° period.
    motored_nm: Vec<f64>,
    /// Gas torque of all cylinders per unit load (N m), same grid.
    combustion_nm: Vec<f64>,
    /// Σ s''(φ) s'(φ) over cylinders (m²/rad²): inertia torque is `−m ω² ·` this.
    inertia_m2: Vec<f64>,
    reciprocating_mass_kg: f64,
    friction_nm: f64,
    friction_viscous_nm_s_rad: f64,
    /// Mean of `motored_nm` (pumping/compression losses, N m).
    pub mean_motored_nm: f64,
    /// Mean of `combustion_nm` (indicated torque at full load, N m).
    pub mean_combustion_nm: f64,
    controller: EngineControllerParams,
    full_load_mean_torque_nm: f64,
}

fn piston_travel(crank_rad: f64, crank_radius_m: f64, lambda: f64) -> f64 {
    let s = crank_rad.sin();
    crank_radius_m * (1.0 - crank_rad.cos())
        + crank_radius_m / lambda * (1.0 - (1.0 - lambda * lambda * s * s).sqrt())
}

/// ds/dφ (m/rad): the lever from piston force to crank torque.
fn piston_lever(crank_rad: f64, crank_radius_m: f64, lambda: f64) -> f64 {
    let s = crank_rad.sin();
    let c = crank_rad.cos();
    crank_radius_m * s * (1.0 + lambda * c / (1.0 - lambda * lambda * s * s).sqrt())
}

/// Steps per crank degree of the one-cylinder cycle integrated at build.
const STEPS_PER_DEG: usize = 8;
/// Points of the one-cylinder grid over 720° of crank.
const CYCLE_POINTS: usize = 720 * STEPS_PER_DEG;
/// Heat released per cycle of the fired reference cycle (J); rescaled to the rated torque.
const UNIT_HEAT_J: f64 = 1000.0;
/// Crank angles (deg) of the four cylinders' cycles, 180° apart.
const CYLINDER_OFFSETS_DEG: [usize; 4] = [0, 180, 360, 540];

/// The crank train of one cylinder: volume and lever against crank angle.
struct CrankTrain {
    crank_radius_m: f64,
    /// Crank radius over conrod length.
    lambda: f64,
    piston_area_m2: f64,
    clearance_m3: f64,
}

impl CrankTrain {
    fn new(p: &EngineParams) -> CrankTrain {
        let piston_area_m2 = PI * p.bore_m * p.bore_m / 4.0;
        let swept_m3 = piston_area_m2 * p.stroke_m;
        CrankTrain {
            crank_radius_m: p.stroke_m / 2.0,
            lambda: p.conrod_ratio,
            piston_area_m2,
            clearance_m3: swept_m3 / (p.compression_ratio - 1.0),
        }
    }

    fn volume_m3(&self, crank_rad: f64) -> f64 {
        self.clearance_m3
            + self.piston_area_m2 * piston_travel(crank_rad, self.crank_radius_m, self.lambda)
    }

    fn lever_m(&self, crank_rad: f64) -> f64 {
        piston_lever(crank_rad, self.crank_radius_m, self.lambda)
    }

    /// s'(φ) s''(φ) (m²/rad²), s'' by a central difference: reciprocating inertia is
    /// `−m ω² ·` this.
    fn inertia_lever_m2(&self, crank_rad: f64) -> f64 {
        let h = 1e-4;
        let s1 = self.lever_m(crank_rad);
        let s2 = (self.lever_m(crank_rad + h) - self.lever_m(crank_rad - h)) / (2.0 * h);
        s1 * s2
    }
}

/// The grid step of the one-cylinder cycle (rad).
fn cycle_step_rad() -> f64 {
    (720.0f64 / CYCLE_POINTS as f64).to_radians()
}

/// One cylinder's pressure (Pa) over 720° releasing `heat_j` per cycle; crank angle 0 =
/// gas-exchange TDC, 360° = firing TDC.
fn cylinder_pressure_pa(p: &EngineParams, crank: &CrankTrain, heat_j: f64) -> Vec<f64> {
    let dphi = cycle_step_rad();
    let mut pressure = vec![p.intake_pressure_pa; CYCLE_POINTS];
    let start = (360.0 - p.wiebe_start_deg_btdc).to_radians();
    let duration = p.wiebe_duration_deg.to_radians();
    let burnt = |phi: f64| -> f64 {
        if phi <= start {
            0.0
        } else {
            1.0 - (-p.wiebe_a * ((phi - start) / duration).powf(p.wiebe_m + 1.0)).exp()
        }
    };
    let n = p.polytropic_exponent;
    let i0 = 180 * STEPS_PER_DEG;
    let i1 = 540 * STEPS_PER_DEG;
    let mut pr = p.intake_pressure_pa;
    for (i, slot) in pressure.iter_mut().enumerate().take(i1).skip(i0) {
        *slot = pr;
        // Closed cycle: dp = −n p dV/V + (n−1) dQ/V (explicit midpoint in φ).
        let phi = i as f64 * dphi;
        let v0 = crank.volume_m3(phi);
        let v1 = crank.volume_m3(phi + dphi);
        let vm = 0.5 * (v0 + v1);
        let dq = heat_j * (burnt(phi + dphi) - burnt(phi));
        let dp = |pp: f64| -n * pp * (v1 - v0) / vm + (n - 1.0) * dq / vm;
        let half = pr + 0.5 * dp(pr);
        pr += dp(half);
    }
    // Exhaust stroke at crankcase (ambient) pressure after blow-down.
    for slot in pressure.iter_mut().skip(i1) {
        *slot = p.crankcase_pressure_pa;
    }
    pressure
}

/// One cylinder's gas torque (N m) on the 720° grid from its pressure above `reference_pa`.
fn cylinder_torque_nm(crank: &CrankTrain, pressure_pa: &[f64], reference_pa: f64) -> Vec<f64> {
    let dphi = cycle_step_rad();
    pressure_pa
        .iter()
        .enumerate()
        .map(|(i, &pr)| (pr - reference_pa) * crank.piston_area_m2 * crank.lever_m(i as f64 * dphi))
        .collect()
}

/// A one-cylinder table at a crank angle (deg within 0..720), linearly interpolated.
fn sample_cylinder(table: &[f64], crank_deg: f64) -> f64 {
    let pos = crank_deg * STEPS_PER_DEG as f64;
    let i = pos.floor() as usize % CYCLE_POINTS;
    let j = (i + 1) % CYCLE_POINTS;
    let f = pos - pos.floor();
    table[i] * (1.0 - f) + table[j] * f
}

/// The four cylinders summed onto the 180° period: motored torque (N m), torque of the unit
/// heat release (N m) and the inertia lever (m²/rad²), `points + 1` values each.
fn four_cylinder_tables(
    crank: &CrankTrain,
    motored_cyl_nm: &[f64],
    heat_cyl_nm: &[f64],
    points: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut motored_nm = Vec::with_capacity(points + 1);
    let mut heat_nm = Vec::with_capacity(points + 1);
    let mut inertia_m2 = Vec::with_capacity(points + 1);
    for k in 0..=points {
        let deg = 180.0 * k as f64 / points as f64;
        let mut tm = 0.0;
        let mut th = 0.0;
        let mut ti = 0.0;
        for off in CYLINDER_OFFSETS_DEG {
            let d = (deg + off as f64) % 720.0;
            tm += sample_cylinder(motored_cyl_nm, d);
            th += sample_cylinder(heat_cyl_nm, d);
            ti += crank.inertia_lever_m2(d.to_radians());
        }
        motored_nm.push(tm);
        heat_nm.push(th);
        inertia_m2.push(ti);
    }
    (motored_nm, heat_nm, inertia_m2)
}

impl Engine {
    pub fn new(p: &EngineParams) -> Engine {
        let crank = CrankTrain::new(p);
        let p_motored = cylinder_pressure_pa(p, &crank, 0.0);
        let p_fired = cylinder_pressure_pa(p, &crank, UNIT_HEAT_J);
        let p_heat: Vec<f64> = p_fired.iter().zip(&p_motored).map(|(a, b)| a - b).collect();
        let t_motored_cyl = cylinder_torque_nm(&crank, &p_motored, p.crankcase_pressure_pa);
        let t_heat_cyl = cylinder_torque_nm(&crank, &p_heat, 0.0);
        let n = p.table_points_per_180_deg;
        let (motored_nm, heat_nm, inertia_m2) =
            four_cylinder_tables(&crank, &t_motored_cyl, &t_heat_cyl, n);
        let mean = |v: &[f64]| v[..n].iter().sum::<f64>() / n as f64;
        let mean_motored_nm = mean(&motored_nm);
        let mean_heat = mean(&heat_nm);
        // Scale the heat release so that full load gives the rated mean brake torque.
        let full_heat_scale =
            (p.full_load_mean_torque_nm + p.friction_nm - mean_motored_nm) / mean_heat;
        let combustion_nm: Vec<f64> = heat_nm.iter().map(|t| t * full_heat_scale).collect();
        let mean_combustion_nm = mean(&combustion_nm);
        Engine {
            motored_nm,
            combustion_nm,
            inertia_m2,
            reciprocating_mass_kg: p.reciprocating_mass_kg,
            friction_nm: p.friction_nm,
            friction_viscous_nm_s_rad: p.friction_viscous_nm_s_rad,
            mean_motored_nm,
            mean_combustion_nm,
            controller: p.controller.clone(),
            full_load_mean_torque_nm: p.full_load_mean_torque_nm,
        }
    }

    /// Friction torque (N m, positive opposes forward rotation); fades out at standstill.
    #[inline]
    pub fn friction_torque_nm(&self, speed_rad_s: f64) -> f64 {
        self.friction_nm * speed_rad_s / (speed_rad_s.abs() + 1.0)
            + self.friction_viscous_nm_s_rad * speed_rad_s
    }

    /// Instantaneous crankshaft torque (N m) at crank angle, speed and load in [0, 1].
    #[inline]
    pub fn torque_nm(&self, crank_rad: f64, speed_rad_s: f64, load: f64) -> f64 {
        let n = self.motored_nm.len() - 1;
        let pos = crate::wrap::rem_euclid(crank_rad, PI) * (n as f64 / PI);
        let i = (pos as usize).min(n - 1);
        let f = pos - i as f64;
        let lerp = |t: &[f64]| t[i] + f * (t[i + 1] - t[i]);
        let gas = lerp(&self.motored_nm) + load * lerp(&self.combustion_nm);
        let inertia =
            -self.reciprocating_mass_kg * speed_rad_s * speed_rad_s * lerp(&self.inertia_m2);
        gas + inertia - self.friction_torque_nm(speed_rad_s)
    }

    /// Mean brake torque (N m) at a speed and load: what an engine ECU reports as actual torque.
    #[inline]
    pub fn mean_torque_nm(&self, speed_rad_s: f64, load: f64) -> f64 {
        self.mean_motored_nm + load * self.mean_combustion_nm - self.friction_torque_nm(speed_rad_s)
    }

    pub fn full_load_mean_torque_nm(&self) -> f64 {
        self.full_load_mean_torque_nm
    }
}

/// The engine controller's state: idle integrator and the lagged load.
#[derive(Debug, Clone, Copy, Default)]
pub struct EngineController {
    pub load: f64,
    idle_integral_nm: f64,
}

impl EngineController {
    /// Load demand in [0, 1] from pedal (0..1), a TCU torque reduction (N m, ≥ 0) and the speed.
    pub fn update(
        &mut self,
        engine: &Engine,
        pedal: f64,
        reduction_nm: f64,
        speed_rad_s: f64,
        dt_s: f64,
    ) -> f64 {
        let c = &engine.controller;
        let rpm_to_rad = PI / 30.0;
        let mut request_nm =
            pedal.clamp(0.0, 1.0) * engine.full_load_mean_torque_nm - reduction_nm.max(0.0);
        let idle_error = c.idle_speed_rpm * rpm_to_rad - speed_rad_s;
        if idle_error > 0.0 {
            self.idle_integral_nm = (self.idle_integral_nm
                + c.idle_integral_nm_per_rad * idle_error * dt_s)
                .min(engine.full_load_mean_torque_nm);
        } else {
            self.idle_integral_nm =
                (self.idle_integral_nm + c.idle_integral_nm_per_rad * idle_error * dt_s).max(0.0);
        }
        let idle_nm = c.idle_gain_nm_per_rad_s * idle_error.max(0.0) + self.idle_integral_nm;
        request_nm = request_nm.max(idle_nm);
        let over = speed_rad_s - c.limit_speed_rpm * rpm_to_rad;
        if over > 0.0 {
            request_nm -= c.limit_gain_nm_per_rad_s * over;
        }
        let gross = request_nm + engine.friction_torque_nm(speed_rad_s) - engine.mean_motored_nm;
        let target = (gross / engine.mean_combustion_nm).clamp(0.0, 1.0);
        self.load += (target - self.load) * (dt_s / c.load_lag_s).min(1.0);
        self.load
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::EngineControllerParams;

    pub(crate) fn params() -> EngineParams {
        EngineParams {
            flywheel_inertia_kg_m2: 0.1,
            cylinders: 4,
            bore_m: 0.086,
            stroke_m: 0.086,
            conrod_ratio: 0.3,
            compression_ratio: 10.0,
            reciprocating_mass_kg: 0.55,
            intake_pressure_pa: 1.0e5,
            crankcase_pressure_pa: 1.0e5,
            polytropic_exponent: 1.3,
            wiebe_start_deg_btdc: 15.0,
            wiebe_duration_deg: 60.0,
            wiebe_a: 5.0,
            wiebe_m: 2.0,
            full_load_mean_torque_nm: 200.0,
            friction_nm: 15.0,
            friction_viscous_nm_s_rad: 0.0,
            table_points_per_180_deg: 360,
            controller: EngineControllerParams {
                idle_speed_rpm: 800.0,
                idle_gain_nm_per_rad_s: 2.0,
                idle_integral_nm_per_rad: 20.0,
                limit_speed_rpm: 6000.0,
                limit_gain_nm_per_rad_s: 20.0,
                load_lag_s: 0.05,
            },
        }
    }

    fn mean_over_cycle(e: &Engine, speed: f64, load: f64) -> f64 {
        let n = 3600;
        (0..n)
            .map(|i| e.torque_nm(i as f64 / n as f64 * PI, speed, load))
            .sum::<f64>()
            / n as f64
    }

    /// Amplitude of the 2nd engine order (the 1st harmonic of the 180° period) at full load.
    fn second_order_nm(e: &Engine, speed: f64) -> f64 {
        let n = 3600;
        let (mut c, mut s) = (0.0, 0.0);
        for i in 0..n {
            let th = i as f64 / n as f64 * PI;
            let t = e.torque_nm(th, speed, 1.0);
            c += t * (2.0 * th).cos();
            s += t * (2.0 * th).sin();
        }
        2.0 * (c * c + s * s).sqrt() / n as f64
    }

    #[test]
    fn full_load_mean_torque_is_the_rated_one() {
        let e = Engine::new(&params());
        let m = mean_over_cycle(&e, 400.0, 1.0);
        assert!((m - 200.0).abs() < 1.0, "mean {m}");
        assert!((e.mean_torque_nm(400.0, 1.0) - 200.0).abs() < 1.0);
    }

    #[test]
    fn inertia_torque_has_zero_mean_and_cancels_part_of_second_order_at_4000_rpm() {
        let e = Engine::new(&params());
        let w = 4000.0 * PI / 30.0;
        let mut no_inertia = params();
        no_inertia.reciprocating_mass_kg = 0.0;
        let e0 = Engine::new(&no_inertia);
        let gas_only = second_order_nm(&e0, w);
        let with_inertia = second_order_nm(&e, w);
        assert!(
            with_inertia < gas_only,
            "gas {gas_only} vs with inertia {with_inertia}"
        );
        let mean_inertia = mean_over_cycle(&e, w, 1.0) - mean_over_cycle(&e0, w, 1.0);
        assert!(mean_inertia.abs() < 0.5, "inertia mean {mean_inertia}");
    }

    #[test]
    fn controller_holds_idle_and_honours_reduction() {
        let e = Engine::new(&params());
        let mut c = EngineController::default();
        let idle = 800.0 * PI / 30.0;
        let l = c.update(&e, 0.0, 0.0, idle - 20.0, 0.1);
        assert!(l > 0.0, "idle governor gives load below idle");
        let mut c = EngineController::default();
        for _ in 0..100 {
            c.update(&e, 1.0, 0.0, 300.0, 0.01);
        }
        let full = c.load;
        let mut c = EngineController::default();
        for _ in 0..100 {
            c.update(&e, 1.0, 100.0, 300.0, 0.01);
        }
        assert!(
            c.load < 0.7 * full,
            "reduction lowers the load: {} vs {full}",
            c.load
        );
    }
}
