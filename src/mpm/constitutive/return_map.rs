//! Return mapping in principal stresses (compression positive, sorted s1 ≥ s2 ≥ s3) onto the
//! card's yield surface ([`crate::material::surface`] defines each surface): the driver and the
//! part the Mohr–Coulomb family shares. Each surface's own step is in its file:
//! `mohr_coulomb.rs`, `nonlinear_f.rs`, `drucker_prager.rs` beside this file.
//!
//! A trial state `s_tr = s(e_tr)` with `f(s_tr) > 0` returns along the plastic flow
//! `Δe_p = Δγ ∂g/∂s` of the potential with dilatancy angle ψ, through the elastic stiffness
//! `D = λ 1⊗1 + 2μ I` (tangent moduli at the trial strain; exact for constant moduli):
//! `s = s_tr − Δγ D n_g`. For the Mohr–Coulomb family (linear Mohr–Coulomb and F, whose yield
//! functions depend on s1 and s3 only) the potential is `g = (s1 − s3) − (s1 + s3) sin ψ`,
//! `n_g = (1 − sin ψ, 0, −1 − sin ψ)`; ψ = 0 (the default) flows without volume change, ψ = φ
//! is associated (the closest point in the energy norm). Its return has three cases (the
//! "improved" return of de Souza Neto et al., Computational Methods for Plasticity, §8.2,
//! with no smoothing):
//! 1. main plane: the surface's own Δγ; valid if the order s1 ≥ s2 ≥ s3 survives;
//! 2. else the edge it crossed — s1 = s2 (extension, when s2 would pass s1) or s2 = s3
//!    (compression) — with both planes active: Newton on the two active functions for
//!    (Δγ_a, Δγ_b) (one step is exact for linear Mohr–Coulomb), valid if both are ≥ 0 and the
//!    state is not past the apex;
//! 3. else the apex: the hydrostatic state of the surface (zero stress without cohesion or
//!    tension: separating material keeps no stress).
//!
//! The plastic dissipation of the step, per unit volume, is `s_new · (e_tr − e_new)` in
//! principal values (backward Euler of τ : ∇v_P, supplement D).

use super::material::Material;
use super::principal::{Angles, axpy, dot, stiff, value, yield_13};
use crate::material::mohr_coulomb_planes;
use crate::material::{Principal, Surface};

pub use super::principal::{Case, apex_pressure};

/// The returned state, in the principal frame of the trial strain (unsorted, as given).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Returned {
    /// Principal Hencky strains, tension positive.
    pub strain: [f64; 3],
    /// Principal Kirchhoff stresses, tension positive, Pa.
    pub stress_pa: [f64; 3],
    pub dissipation_jm3: f64,
    pub plastic_strain: f64,
    pub case: Case,
}

/// Return in sorted principal stresses (module doc); `(s_new, case)`.
pub fn return_sorted(
    surface: &Surface,
    psi_deg: f64,
    bulk: f64,
    mu: f64,
    s_tr: [f64; 3],
) -> ([f64; 3], Case) {
    return_sorted_with(surface, &Angles::of(surface, psi_deg), bulk, mu, s_tr, None)
}

/// [`return_sorted`] with the material's [`Angles`], and for the Mohr–Coulomb family the
/// trial's yield value and gradient of its major and minor stresses if the caller has them
/// (`trial`: an F value is an inner solve).
fn return_sorted_with(
    surface: &Surface,
    angles: &Angles,
    bulk: f64,
    mu: f64,
    s_tr: [f64; 3],
    trial: Option<(f64, [f64; 3])>,
) -> ([f64; 3], Case) {
    let lambda = bulk - 2.0 * mu / 3.0;
    let p_tr = (s_tr[0] + s_tr[1] + s_tr[2]) / 3.0;
    let apex = angles.apex_pa;
    let at_apex = |p: f64| ([p, p, p], Case::Apex);
    if let Surface::DruckerPrager { slope, cohesion_pa } = *surface {
        return super::drucker_prager::radial_return(slope, cohesion_pa, angles, bulk, mu, s_tr);
    }
    let flows = mohr_coulomb_planes(angles.sin_psi);
    let dn_a = stiff(lambda, mu, flows[0]);
    let past_apex = |s: [f64; 3]| {
        apex.is_some_and(|a| (s[0] + s[1] + s[2]) / 3.0 < a - 1e-9 * a.abs().max(1.0))
    };
    // Without dilatancy every branch keeps the mean stress (the flows have no trace), so a
    // trial past the apex ends there: the plane and the edge would be tried and refused as
    // past it (for F, after up to 60 Newton steps of two inner solves each, which were most
    // of an F column's time).
    if angles.sin_psi == 0.0 && past_apex(s_tr) {
        return at_apex(apex.unwrap_or(p_tr));
    }

    // 1. Main plane.
    let (f_tr, grad) = trial.unwrap_or_else(|| yield_13(surface, angles, s_tr, 0, 2));
    let dg = match surface {
        Surface::MohrCoulomb { .. } => {
            Some(super::mohr_coulomb::plane_multiplier(f_tr, grad, dn_a))
        }
        _ => super::nonlinear_f::plane_multiplier(
            surface,
            angles,
            mu,
            s_tr,
            p_tr,
            (f_tr, grad),
            dn_a,
        ),
    };
    // Without a main-plane root, the edge is the one s1 and s3 would cross first: s2 above
    // the point where they meet means s1 reaches s2 (extension).
    let (s, dg) = match dg {
        Some(dg) => (axpy(s_tr, -dg, dn_a), dg),
        None => {
            let g_max = 0.5 * (s_tr[0] - s_tr[2]) / (2.0 * mu);
            (axpy(s_tr, -g_max, dn_a), g_max)
        }
    };
    if s[0] >= s[1] && s[1] >= s[2] && !past_apex(s) && surface_zero(surface, angles, s, p_tr) {
        return (s, Case::Plane);
    }

    // 2. The edge crossed: a second active pair.
    let (case, pair_b, ng_b) = if s[1] > s[0] {
        (Case::EdgeExtension, (1usize, 2usize), flows[2])
    } else {
        (Case::EdgeCompression, (0usize, 1usize), flows[1])
    };
    let dn_b = stiff(lambda, mu, ng_b);
    let at = |ga: f64, gb: f64| axpy(axpy(s_tr, -ga, dn_a), -gb, dn_b);
    let mut ga = 0.5 * dg;
    let mut gb = 0.5 * dg;
    let mut ok = false;
    // The yield values' round-off: f is a difference of stresses of the trial's size.
    let round_off = 1e-13 * s_tr.iter().fold(1e3f64, |a, x| a.max(x.abs()));
    for _ in 0..60 {
        let st = at(ga, gb);
        let (fa, na) = yield_13(surface, angles, st, 0, 2);
        let (fb, nb) = yield_13(surface, angles, st, pair_b.0, pair_b.1);
        // Both planes met to round-off. (A step test alone, relative to Δγ, failed for a
        // trial barely outside, Δγ ~ 1e-9: the steps that round-off leaves, 1e-20, stay
        // above 1e-13 Δγ, and the state went to the apex, dropping its stress.)
        if fa.abs() + fb.abs() <= round_off {
            ok = true;
            break;
        }
        let (j11, j12) = (dot(na, dn_a), dot(na, dn_b));
        let (j21, j22) = (dot(nb, dn_a), dot(nb, dn_b));
        let det = j11 * j22 - j12 * j21;
        if det.abs() < 1e-300 {
            break;
        }
        let da = (fa * j22 - fb * j12) / det;
        let db = (j11 * fb - j21 * fa) / det;
        ga += da;
        gb += db;
        let scale = dg.abs().max(1e-300);
        if da.abs() + db.abs() <= 1e-13 * scale {
            ok = true;
            break;
        }
        if matches!(surface, Surface::MohrCoulomb { .. }) {
            // Linear: one step is exact; a second confirms it.
            continue;
        }
    }
    let s = at(ga, gb);
    if ok && ga >= -1e-12 * dg.abs() && gb >= -1e-12 * dg.abs() && !past_apex(s) {
        // The two equal principal stresses are equal to round-off: make them exactly so.
        let mut s = s;
        if case == Case::EdgeExtension {
            let m = 0.5 * (s[0] + s[1]);
            s[0] = m;
            s[1] = m;
        } else {
            let m = 0.5 * (s[1] + s[2]);
            s[1] = m;
            s[2] = m;
        }
        return (s, case);
    }

    // 3. The apex.
    at_apex(apex.unwrap_or(p_tr))
}

/// Whether `s` is on the surface (to the solver's tolerance).
fn surface_zero(surface: &Surface, angles: &Angles, s: [f64; 3], p_tr: f64) -> bool {
    yield_13(surface, angles, s, 0, 2).0.abs() <= 1e-8 * p_tr.abs().max(1e3)
}

/// The full return from principal Hencky strains (tension positive, any order).
pub fn return_map(m: &Material, eps: [f64; 3]) -> Returned {
    let e_tr = eps.map(|x| -x);
    let s_tr = m.elastic().stress(e_tr);
    // Descending, ties in index order: the ascending order of the negated values.
    let order = crate::math::ascending(s_tr.map(|x| -x));
    let sorted = order.map(|i| s_tr[i]);
    // The Mohr–Coulomb family's value of the major and minor stresses is the return's first
    // step too: worked out once.
    let trial = match m.surface() {
        Surface::DruckerPrager { .. } => None,
        _ => Some(yield_13(m.surface(), m.angles(), sorted, 0, 2)),
    };
    let f = trial.map_or_else(
        || {
            value(
                m.surface(),
                m.angles(),
                Principal {
                    s1: sorted[0],
                    s2: sorted[1],
                    s3: sorted[2],
                },
            )
        },
        |(f, _)| f,
    );
    if f <= 0.0 {
        return Returned {
            strain: eps,
            stress_pa: s_tr.map(|x| -x),
            dissipation_jm3: 0.0,
            plastic_strain: 0.0,
            case: Case::Elastic,
        };
    }
    let (b, mu) = m.elastic().moduli(e_tr);
    let (s_sorted, case) = return_sorted_with(m.surface(), m.angles(), b, mu, sorted, trial);
    let mut s_new = [0.0; 3];
    for (k, &i) in order.iter().enumerate() {
        s_new[i] = s_sorted[k];
    }
    let e_new = m.elastic().strain(s_new);
    let de = [e_tr[0] - e_new[0], e_tr[1] - e_new[1], e_tr[2] - e_new[2]];
    Returned {
        strain: e_new.map(|x| -x),
        stress_pa: s_new.map(|x| -x),
        dissipation_jm3: dot(s_new, de),
        plastic_strain: dot(de, de).sqrt(),
        case,
    }
}
