//! The driveline linearised about steady running in one gear, and its modes: what rings after a
//! shift and how fast it dies away.

use super::*;
use crate::modal::{modes, Mode};
use nalgebra::DMatrix;

/// A linear spring-damper on the deflection `Σ a_i θ_i` of a few bodies.
struct Coupling {
    terms: [(usize, f64); 2],
    k: f64,
    c: f64,
}

impl DriveLine {
    /// Modes (lowest first, rigid-body mode left out) of the driveline running in `gear`
    /// (1..=6): its clutch stuck (flywheel and hub one body), its dog engaged, its mesh and its
    /// shaft's final-drive mesh in contact at their mean stiffness with their contact damping;
    /// the other clutch open and the other shaft in neutral; the free wheels' teeth apart (no
    /// coupling). Bodies left with no coupling to the engine are not part of it.
    pub fn modes_in_gear(&self, gear: u8) -> Vec<Mode> {
        if !(1..=6).contains(&gear) {
            return Vec::new();
        }
        let g = usize::from(gear);
        let shaft = (g - 1) % 2;
        let spring = |s: &TorsionSpring| Coupling {
            terms: [(s.a, 1.0), (s.b, -1.0)],
            k: s.k_n_m_rad,
            c: s.c_n_m_s_rad,
        };
        let mesh = |i: usize| {
            let m = &self.meshes[i];
            let (p, w) = self.mesh_bodies[i];
            Coupling {
                terms: [(p, m.pinion_radius_m), (w, -m.wheel_radius_m)],
                k: m.mean_stiffness_n_m,
                c: m.contact_damping_n_s_m,
            }
        };
        let mut couplings: Vec<Coupling> = self.shafts.iter().map(spring).collect();
        couplings.push(mesh(g - 1));
        couplings.push(mesh(6 + shaft));
        couplings.push(spring(&self.dog[g - 1]));
        couplings.extend(self.axle.iter().map(spring));
        // The stuck clutch makes flywheel and hub one degree of freedom.
        let hub = CLUTCH_HUB[shaft];
        let merged = |b: usize| if b == hub { F } else { b };
        let mut reached = [false; BODY_COUNT];
        reached[F] = true;
        loop {
            let mut grew = false;
            for c in &couplings {
                let [a, b] = c.terms.map(|(i, _)| merged(i));
                if reached[a] != reached[b] {
                    reached[a] = true;
                    reached[b] = true;
                    grew = true;
                }
            }
            if !grew {
                break;
            }
        }
        let mut dof = [usize::MAX; BODY_COUNT];
        let mut mass = Vec::new();
        let mut names = Vec::new();
        for b in 0..BODY_COUNT {
            if reached[b] && merged(b) == b {
                dof[b] = mass.len();
                mass.push(self.inertia[b] + if b == F { self.inertia[hub] } else { 0.0 });
                names.push(BODY_NAMES[b].to_string());
            }
        }
        let n = mass.len();
        let mut k = DMatrix::zeros(n, n);
        let mut c = DMatrix::zeros(n, n);
        for cp in &couplings {
            let terms = cp.terms.map(|(b, a)| (dof[merged(b)], a));
            if terms.iter().any(|&(d, _)| d == usize::MAX) {
                continue;
            }
            for &(i, ai) in &terms {
                for &(j, aj) in &terms {
                    k[(i, j)] += cp.k * ai * aj;
                    c[(i, j)] += cp.c * ai * aj;
                }
            }
        }
        modes(&mass, &k, &c, &names, 0.1)
    }
}
