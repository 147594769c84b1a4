//! Homogenized stress and the energy ledger (supplement A.4, D; DESIGN.md conventions).
//!
//! Stress (tension positive), from the Hill–Mandel principle of virtual power:
//! `σ = −(1/|Ω|) [Σ_c f_c ⊗ l_c + Σ_p m_p v'_p ⊗ v'_p]`, `f_c` the force on j from i and
//! `l_c = x_j + H n_c − x_i` the branch vector across the periodic image. It is reported
//! symmetrized, with the norm of its antisymmetric part as the check of rotational
//! equilibrium (it vanishes when every grain's torque balances).
//!
//! The ledger: the work done on the cell `W = ∫ |Ω| σ : L dt` (trapezoidal in time) must equal
//! the change of stored energy (kinetic of fluctuations and rotations, elastic in contacts)
//! plus what was dissipated (Coulomb slip, normal dashpots, local damping, and the numerical
//! removal of mean fluctuation momentum). [`Ledger::imbalance_j`] is the difference.

use glam::DMat3;
use serde::Serialize;

use super::world::World;
use crate::math::{frobenius, sym, sym_eigen};

/// Cumulated energies since the start, J.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Ledger {
    pub work_j: f64,
    pub dissipated_friction_j: f64,
    pub dissipated_damping_j: f64,
    pub dissipated_local_j: f64,
    pub dissipated_numerical_j: f64,
    /// Kinetic + elastic energy at the start, J.
    pub stored_start_j: f64,
}

impl Ledger {
    pub fn start(&mut self, kinetic_j: f64, elastic_j: f64) {
        *self = Self {
            stored_start_j: kinetic_j + elastic_j,
            ..Self::default()
        };
    }

    pub fn dissipated_j(&self) -> f64 {
        self.dissipated_friction_j
            + self.dissipated_damping_j
            + self.dissipated_local_j
            + self.dissipated_numerical_j
    }

    /// W − ΔE_stored − D, J: zero for an exact ledger.
    pub fn imbalance_j(&self, kinetic_j: f64, elastic_j: f64) -> f64 {
        self.work_j - (kinetic_j + elastic_j - self.stored_start_j) - self.dissipated_j()
    }
}

/// Invariants of a stress tensor in the soil-mechanics convention.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StressInvariants {
    /// Mean pressure p = −tr(σ)/3, Pa, compression positive.
    pub p_pa: f64,
    /// Deviatoric stress q = sqrt(3 J2), Pa.
    pub q_pa: f64,
    /// Lode angle, degrees: −30 in triaxial compression (s2 = s3), +30 in extension.
    pub lode_deg: f64,
    /// Compression-positive principal stresses s1 >= s2 >= s3, Pa.
    pub principal_pa: [f64; 3],
}

/// p, q, Lode angle and principal values of a (tension-positive) stress.
pub fn invariants(sigma: DMat3) -> StressInvariants {
    let (w, _) = sym_eigen(sym(sigma));
    // Tension-positive ascending eigenvalues -> compression-positive descending.
    let s = [-w[0], -w[1], -w[2]];
    let p = (s[0] + s[1] + s[2]) / 3.0;
    let j2 = ((s[0] - s[1]).powi(2) + (s[1] - s[2]).powi(2) + (s[2] - s[0]).powi(2)) / 6.0;
    let q = (3.0 * j2).sqrt();
    let lode = if s[0] - s[2] > 1e-12 * p.abs().max(1e-300) {
        ((2.0 * s[1] - s[0] - s[2]) / (3f64.sqrt() * (s[0] - s[2])))
            .atan()
            .to_degrees()
    } else {
        0.0
    };
    StressInvariants {
        p_pa: p,
        q_pa: q,
        lode_deg: lode,
        principal_pa: s,
    }
}

/// Everything measured at one output time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Measurement {
    pub time_s: f64,
    pub step: u64,
    /// Cell strain ∫ sym(L) dt.
    pub strain: DMat3,
    /// Symmetrized total stress, Pa (tension positive).
    pub stress_pa: DMat3,
    pub contact_stress_pa: DMat3,
    pub kinetic_stress_pa: DMat3,
    /// Norm of the antisymmetric part of the total stress, Pa.
    pub antisymmetric_pa: f64,
    pub invariants: StressInvariants,
    pub solid_fraction: f64,
    /// Mean number of touching neighbours per grain (a pair counts once however many points).
    pub coordination: f64,
    /// The same without rattlers (grains with fewer than 2 contacts, removed recursively).
    pub coordination_no_rattlers: f64,
    pub rattler_fraction: f64,
    pub contacts: usize,
    pub contact_points: usize,
    pub kinetic_j: f64,
    pub elastic_j: f64,
    pub ledger: Ledger,
    pub imbalance_j: f64,
}

impl World {
    /// Measure the current state (supplement A.4).
    pub fn measure(&self) -> Measurement {
        let (contact, kinetic) = self.stress_parts();
        let total = contact + kinetic;
        let antisym = frobenius((total - total.transpose()) * 0.5);
        let v_grains: f64 = self
            .bodies
            .iter()
            .map(|b| self.kinds[b.kind as usize].volume_m3)
            .sum();
        let n = self.bodies.len();
        let mut degree = vec![0usize; n];
        let mut contacts = 0;
        let mut points = 0;
        let mut edges = Vec::new();
        for p in self.pairs() {
            if p.points.is_empty() {
                continue;
            }
            contacts += 1;
            points += p.points.len();
            let (i, j) = (p.key.i as usize, p.key.j as usize);
            degree[i] += 1;
            degree[j] += 1;
            edges.push((i, j));
        }
        let (z_all, z_mech, rattlers) = coordination(n, &edges, &degree);
        let kinetic_j = self.kinetic_energy();
        let elastic_j = self.elastic_energy();
        Measurement {
            time_s: self.time_s,
            step: self.step,
            strain: self.cell.strain,
            stress_pa: sym(total),
            contact_stress_pa: sym(contact),
            kinetic_stress_pa: sym(kinetic),
            antisymmetric_pa: antisym,
            invariants: invariants(total),
            solid_fraction: v_grains / self.cell.volume_m3(),
            coordination: z_all,
            coordination_no_rattlers: z_mech,
            rattler_fraction: rattlers as f64 / n.max(1) as f64,
            contacts,
            contact_points: points,
            kinetic_j,
            elastic_j,
            ledger: self.ledger,
            imbalance_j: self.ledger.imbalance_j(kinetic_j, elastic_j),
        }
    }
}

/// (Z over all grains, Z without rattlers, number of rattlers).
fn coordination(n: usize, edges: &[(usize, usize)], degree: &[usize]) -> (f64, f64, usize) {
    let z_all = 2.0 * edges.len() as f64 / n.max(1) as f64;
    let mut deg = degree.to_vec();
    let mut rattler = vec![false; n];
    let mut changed = true;
    while changed {
        changed = false;
        for g in 0..n {
            if !rattler[g] && deg[g] < 2 {
                rattler[g] = true;
                changed = true;
                for &(i, j) in edges {
                    if i == g && !rattler[j] {
                        deg[j] = deg[j].saturating_sub(1);
                    } else if j == g && !rattler[i] {
                        deg[i] = deg[i].saturating_sub(1);
                    }
                }
            }
        }
    }
    let kept = rattler.iter().filter(|r| !**r).count();
    let live = edges
        .iter()
        .filter(|(i, j)| !rattler[*i] && !rattler[*j])
        .count();
    let z_mech = if kept > 0 {
        2.0 * live as f64 / kept as f64
    } else {
        0.0
    };
    (z_all, z_mech, n - kept)
}

impl Measurement {
    /// Columns of `series.csv` (SI units; stress tension positive; energies cumulative).
    pub const CSV_HEADER: [&'static str; 31] = [
        "phase",
        "step",
        "time_s",
        "exx",
        "eyy",
        "ezz",
        "exy",
        "exz",
        "eyz",
        "sxx_pa",
        "syy_pa",
        "szz_pa",
        "sxy_pa",
        "sxz_pa",
        "syz_pa",
        "p_pa",
        "q_pa",
        "lode_deg",
        "antisymmetric_pa",
        "solid_fraction",
        "coordination",
        "coordination_no_rattlers",
        "contacts",
        "work_j",
        "kinetic_j",
        "elastic_j",
        "dissipated_friction_j",
        "dissipated_damping_j",
        "dissipated_local_j",
        "dissipated_numerical_j",
        "imbalance_j",
    ];

    /// One `series.csv` row, `phase` first.
    pub fn csv_row(&self, phase: &str) -> Vec<String> {
        let e = self.strain;
        let s = self.stress_pa;
        let l = &self.ledger;
        let mut row = vec![phase.to_string(), self.step.to_string()];
        row.extend(
            [
                self.time_s,
                e.x_axis.x,
                e.y_axis.y,
                e.z_axis.z,
                e.y_axis.x,
                e.z_axis.x,
                e.z_axis.y,
                s.x_axis.x,
                s.y_axis.y,
                s.z_axis.z,
                s.y_axis.x,
                s.z_axis.x,
                s.z_axis.y,
                self.invariants.p_pa,
                self.invariants.q_pa,
                self.invariants.lode_deg,
                self.antisymmetric_pa,
                self.solid_fraction,
                self.coordination,
                self.coordination_no_rattlers,
                self.contacts as f64,
                l.work_j,
                self.kinetic_j,
                self.elastic_j,
                l.dissipated_friction_j,
                l.dissipated_damping_j,
                l.dissipated_local_j,
                l.dissipated_numerical_j,
                self.imbalance_j,
            ]
            .iter()
            .map(|v| format!("{v:.9e}")),
        );
        row
    }
}
