//! Measurement of the packing (supplement A.4; docs/DESIGN.md, conventions): homogenized stress,
//! energies, coordination, solid fraction.
//!
//! Stress (tension positive), from the Hill–Mandel principle of virtual power:
//! `σ = −(1/|Ω|) [Σ_c f_c ⊗ l_c + Σ_p m_p v'_p ⊗ v'_p]`, `f_c` the force on j from i and
//! `l_c = x_j + H n_c − x_i` the branch vector across the periodic image. It is reported
//! symmetrized, with the norm of its antisymmetric part as the check of rotational
//! equilibrium (it vanishes when every grain's torque balances).
//!
//! Measurement also holds the energies the ledger ([`super::ledger`]) is checked against:
//! the kinetic energy of fluctuations and rotations and the elastic energy of the contacts.

use glam::{DMat3, DVec3};
use serde::Serialize;

use super::body::Body;
use super::integrate::{KineticSum, kinetic_chunk};
use super::ledger::Ledger;
use super::world::World;
use crate::math::{frobenius, sym, sym_eigen};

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
    /// The homogenized Cauchy stress (tension positive, Pa, not symmetrized):
    /// σ = −(1/|Ω|) [Σ_c f_c ⊗ l_c + Σ_p m_p v'_p ⊗ v'_p].
    pub fn stress(&self) -> DMat3 {
        let (contact, kinetic) = self.stress_parts();
        contact + kinetic
    }

    /// The contact and kinetic parts of the stress, Pa.
    pub fn stress_parts(&self) -> (DMat3, DMat3) {
        self.stress_from(self.kinetic_sum())
    }

    /// Σ_p m_p v'_p ⊗ v'_p, kg m2/s2: in body order within chunks of [`kinetic_chunk`]
    /// bodies, the chunks in order (as the step sums it).
    fn kinetic_sum(&self) -> DMat3 {
        let chunk = |bodies: &[Body]| {
            let mut kin = KineticSum::default();
            for b in bodies {
                kin.add(b, &self.kinds[b.kind as usize]);
            }
            kin.matrix()
        };
        let size = kinetic_chunk(self.bodies.len());
        self.bodies
            .chunks(size)
            .map(chunk)
            .fold(DMat3::ZERO, |a, b| a + b)
    }

    /// The contact and kinetic stress parts, given the kinetic sum.
    pub(super) fn stress_from(&self, kin: DMat3) -> (DMat3, DMat3) {
        let v = self.cell.volume_m3();
        (self.fabric_sum() * (-1.0 / v), kin * (-1.0 / v))
    }

    /// Kinetic energy of the fluctuations and of rotation, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.bodies
            .iter()
            .map(|b| {
                let k = &self.kinds[b.kind as usize];
                let w = b.angular_velocity(k.inertia_kgm2);
                0.5 * k.mass_kg * b.velocity_ms.length_squared() + 0.5 * w.dot(b.angular_momentum)
            })
            .sum()
    }

    /// Kinetic energy (as [`World::kinetic_energy`]) of the grains that touch another: a
    /// rattler flying free in its cage carries no stress, and local damping (proportional to
    /// the force) cannot slow it.
    pub fn kinetic_energy_in_contact(&self) -> f64 {
        let mut touching = vec![false; self.bodies.len()];
        for p in self.pairs().iter().filter(|p| !p.points.is_empty()) {
            touching[p.key.i as usize] = true;
            touching[p.key.j as usize] = true;
        }
        self.bodies
            .iter()
            .zip(touching)
            .filter(|(_, t)| *t)
            .map(|(b, _)| {
                let k = &self.kinds[b.kind as usize];
                let w = b.angular_velocity(k.inertia_kgm2);
                0.5 * k.mass_kg * b.velocity_ms.length_squared() + 0.5 * w.dot(b.angular_momentum)
            })
            .sum()
    }

    /// Elastic energy stored in the contacts, J.
    pub fn elastic_energy(&self) -> f64 {
        self.pairs()
            .iter()
            .flat_map(|p| &p.points)
            .map(|p| {
                let (_, _, kt, e_n) = self.model.stiffness(p.overlap.depth_m, p.overlap.radius_m);
                e_n + p.tangential_n.length_squared() / (2.0 * kt)
            })
            .sum()
    }

    /// Unbalanced-force ratio: the mean net contact force on a grain over the mean force of a
    /// contact point (YADE's `unbalancedForce`); 0 in static equilibrium, 0 without contacts.
    pub fn unbalanced_force_ratio(&self) -> f64 {
        let (sum, count) = self
            .pairs()
            .iter()
            .flat_map(|p| &p.points)
            .fold((0.0, 0usize), |(s, c), p| (s + p.force_n.length(), c + 1));
        if count == 0 || sum == 0.0 {
            return 0.0;
        }
        let force = self.forces().0;
        let net = force.iter().map(|f| f.length()).sum::<f64>() / force.len() as f64;
        net / (sum / count as f64)
    }

    /// Momentum of the fluctuations Σ m v', kg m/s.
    pub fn fluctuation_momentum(&self) -> DVec3 {
        self.bodies
            .iter()
            .map(|b| b.velocity_ms * self.kinds[b.kind as usize].mass_kg)
            .sum()
    }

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
