//! The F surface's main-plane return (docs/DESIGN.md, "The MPM"; supplement B for F itself,
//! [`crate::material::surface`]).
//!
//! F depends on s1 and s3 only, so its return has the Mohr–Coulomb family's three cases
//! ([`super::return_map`]); only the main plane differs: `f(s_tr − Δγ D n_g) = 0` has no
//! closed form, and is solved by safeguarded Newton. f decreases along the path and the Mohr
//! circle's radius vanishes at `Δγ_max = r_tr / (2μ)`, which brackets the root: a Newton step
//! that leaves the bracket is replaced by bisection. The edges (Newton on the two active
//! functions) and the apex (isotropic tension T) are the family's.

use super::principal::{Angles, axpy, dot, yield_13};
use crate::material::Surface;

/// Δγ of the main plane for the sorted trial stresses `s_tr` (mean `p_tr`) with shear modulus
/// `mu`, `trial` the yield value and gradient there and `dn_a` = D n_g; `None` if the plane is
/// not reached (the yield value is still positive where the circle vanishes: its centre is past
/// the apex while the mean stress is not), so the return goes to an edge.
pub(super) fn plane_multiplier(
    surface: &Surface,
    angles: &Angles,
    mu: f64,
    s_tr: [f64; 3],
    p_tr: f64,
    trial: (f64, [f64; 3]),
    dn_a: [f64; 3],
) -> Option<f64> {
    let (f_tr, grad) = trial;
    let path = |g: f64| yield_13(surface, angles, axpy(s_tr, -g, dn_a), 0, 2);
    let g_max = 0.5 * (s_tr[0] - s_tr[2]) / (2.0 * mu);
    // Without dilatancy the path keeps the circle's centre m and shrinks its radius to 0 at
    // g_max, where f is −R_env(m) ≤ 0 unless m is below the tensile point −T (f is then
    // the distance to it): that test, not a yield value (an inner solve).
    let unreached = if angles.sin_psi == 0.0 {
        let Surface::NonlinearMc { tension_pa, .. } = *surface else {
            unreachable!("F's return")
        };
        0.5 * (s_tr[0] + s_tr[2]) < -tension_pa
    } else {
        path(g_max).0 > 0.0
    };
    if unreached {
        return None;
    }
    let (mut lo, mut hi) = (0.0, g_max);
    let mut g = f_tr / dot(grad, dn_a).max(1e-300);
    for _ in 0..100 {
        if !(g > lo && g < hi) {
            g = 0.5 * (lo + hi);
        }
        let (f, gr) = path(g);
        if f > 0.0 {
            lo = g;
        } else {
            hi = g;
        }
        let slope = dot(gr, dn_a);
        g = if slope > 0.0 {
            g + f / slope
        } else {
            0.5 * (lo + hi)
        };
        if (hi - lo) <= 1e-14 * g_max.max(1e-300) || f.abs() <= 1e-12 * p_tr.abs().max(1.0) {
            break;
        }
    }
    Some(g.clamp(0.0, g_max))
}
