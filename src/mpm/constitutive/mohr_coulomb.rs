//! Linear Mohr–Coulomb's return (docs/DESIGN.md, "The MPM"): the planes
//! `f = (s1 − s3) + (s1 + s3) sin φ − 2c cos φ` (compression positive), with the Mohr–Coulomb
//! family's three cases ([`super::return_map`]).
//!
//! Every function is linear in the stresses, so each case is closed form (de Souza Neto et al.,
//! Computational Methods for Plasticity, §8.2.2): the main plane's
//! `Δγ = f_tr / (n_f · D n_g)`, the edge's 2×2 linear system (one Newton step is exact), the
//! apex `p = −c cos φ / sin φ`. With constant moduli the system's matrices are constants of
//! the material, worked out once ([`LinearMc`]) for the eight-lane kernel.

use super::principal::{Angles, dot, stiff};
use crate::material::mohr_coulomb_planes;

/// Δγ of the main plane: the trial yield value `f_tr` over `n_f · D n_g` (`grad` = n_f,
/// `dn_a` = D n_g).
pub(crate) fn plane_multiplier(f_tr: f64, grad: [f64; 3], dn_a: [f64; 3]) -> f64 {
    f_tr / dot(grad, dn_a)
}

/// The constants of linear Mohr–Coulomb's returns with constant moduli (sorted frame), which
/// [`super::return_map`] works out per return: the main plane's `D n_g` and
/// `j11 = n_f · D n_g`, and per edge (compression, extension) the second plane's `D n_g` and
/// the rest of the 2×2 Jacobian. For the lane kernel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LinearMc {
    pub dn_a: [f64; 3],
    pub j11: f64,
    pub edges: [Edge; 2],
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Edge {
    pub dn_b: [f64; 3],
    pub j12: f64,
    pub j21: f64,
    pub j22: f64,
}

impl LinearMc {
    pub(crate) fn of(bulk: f64, mu: f64, angles: &Angles) -> Self {
        let lambda = bulk - 2.0 * mu / 3.0;
        // The potential's flow directions and the yield function's gradients, as in
        // `return_map::return_sorted_with`: main plane, compression edge's second plane, extension's.
        let ng = mohr_coulomb_planes(angles.sin_psi);
        let nf = mohr_coulomb_planes(angles.mohr_coulomb.0);
        let dn_a = stiff(lambda, mu, ng[0]);
        let edge = |ng_b: [f64; 3], nb: [f64; 3]| {
            let dn_b = stiff(lambda, mu, ng_b);
            Edge {
                dn_b,
                j12: dot(nf[0], dn_b),
                j21: dot(nb, dn_a),
                j22: dot(nb, dn_b),
            }
        };
        Self {
            dn_a,
            j11: dot(nf[0], dn_a),
            edges: [edge(ng[1], nf[1]), edge(ng[2], nf[2])],
        }
    }
}
