//! Drucker–Prager's return (docs/DESIGN.md, "The MPM"): the surface
//! `f = q − M p − k` (q the von Mises stress, p the mean stress, compression positive) and
//! the potential `g = q − M_ψ p` with `M_ψ = 6 sin ψ / (3 − sin ψ)` (the cone through
//! Mohr–Coulomb's compression corner at the dilatancy angle ψ).
//!
//! Radial return (de Souza Neto et al., Computational Methods for Plasticity, §8.3.2): with
//! D = λ 1⊗1 + 2μ I the return keeps the deviator's direction, `q = q_tr − 3μ Δγ`,
//! `p = p_tr + B M_ψ Δγ`, and `f = 0` gives `Δγ = f_tr / (3μ + B M M_ψ)`; the apex
//! `p = −k/M` when the deviatoric stress would reverse (or the mean stress pass it).

use super::principal::{Angles, Case};
use crate::material::Principal;

/// The return of the sorted trial principal stresses `s_tr` (compression positive) with bulk
/// modulus `bulk` and shear modulus `mu`; `(s_new, case)`.
pub(super) fn radial_return(
    slope: f64,
    cohesion_pa: f64,
    angles: &Angles,
    bulk: f64,
    mu: f64,
    s_tr: [f64; 3],
) -> ([f64; 3], Case) {
    let p_tr = (s_tr[0] + s_tr[1] + s_tr[2]) / 3.0;
    let apex = angles.apex_pa;
    let sp = angles.sin_psi;
    let q_tr = Principal {
        s1: s_tr[0],
        s2: s_tr[1],
        s3: s_tr[2],
    }
    .q();
    let f_tr = q_tr - slope * p_tr - cohesion_pa;
    let m_psi = 6.0 * sp / (3.0 - sp);
    let dg = f_tr / (3.0 * mu + bulk * slope * m_psi);
    let q = q_tr - 3.0 * mu * dg;
    let p = p_tr + bulk * m_psi * dg;
    if q <= 0.0 || apex.is_some_and(|a| p < a) {
        let p = apex.unwrap_or(p);
        return ([p, p, p], Case::Apex);
    }
    let k = q / q_tr;
    (s_tr.map(|x| p + k * (x - p_tr)), Case::Plane)
}
