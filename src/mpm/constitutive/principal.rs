//! The principal-stress space the return mappings work in (docs/DESIGN.md, "The MPM"):
//! compression-positive principal stresses `[s1, s2, s3]`, the elastic stiffness
//! `D = λ 1⊗1 + 2μ I` on them, the yield function of a (major, minor) pair with its gradient
//! placed at their indices, the surface's apex, the trigonometry of a material worked out once
//! ([`Angles`]), and what a return reports ([`Case`], [`Booked`]). The surfaces themselves are
//! `crate::material::surface`'s; the returns are `return_map.rs` and the files of each surface.

use crate::material::{Principal, Surface};

/// Which branch of the return was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Case {
    #[default]
    Elastic,
    Plane,
    EdgeCompression,
    EdgeExtension,
    Apex,
}

/// What a particle's update books besides its state ([`Update`] without F_E and τ).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Booked {
    /// Plastic dissipation of the step per unit reference volume, J/m3.
    pub dissipation_jm3: f64,
    /// Norm of the plastic Hencky strain increment.
    pub plastic_strain: f64,
    pub case: Case,
}

/// The trigonometry of a material's angles, worked out once: a sine or cosine per particle
/// and step (the Mohr–Coulomb yield value, the plastic potential's ψ) cost as much as the
/// rest of an elastic particle's yield check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Angles {
    /// sin ψ.
    pub sin_psi: f64,
    /// (sin φ, cos φ) of a Mohr–Coulomb surface (zeros for the others).
    pub mohr_coulomb: (f64, f64),
    /// The hydrostatic stress of the surface's apex (Pa, compression positive), if any.
    pub apex_pa: Option<f64>,
}

impl Angles {
    pub(crate) fn of(surface: &Surface, dilatancy_angle_deg: f64) -> Self {
        let mohr_coulomb = match *surface {
            Surface::MohrCoulomb {
                friction_angle_deg, ..
            } => friction_angle_deg.to_radians().sin_cos(),
            _ => (0.0, 0.0),
        };
        Self {
            sin_psi: dilatancy_angle_deg.to_radians().sin(),
            mohr_coulomb,
            apex_pa: apex_pressure(surface),
        }
    }
}

pub(super) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `D v` for D = λ 1⊗1 + 2μ I.
pub(super) fn stiff(lambda: f64, mu: f64, v: [f64; 3]) -> [f64; 3] {
    let t = lambda * (v[0] + v[1] + v[2]);
    v.map(|x| t + 2.0 * mu * x)
}

pub(super) fn axpy(s: [f64; 3], a: f64, v: [f64; 3]) -> [f64; 3] {
    [s[0] + a * v[0], s[1] + a * v[1], s[2] + a * v[2]]
}

pub(super) fn yield_13(
    surface: &Surface,
    a: &Angles,
    s: [f64; 3],
    i: usize,
    k: usize,
) -> (f64, [f64; 3]) {
    // The function of the pair (s_i major, s_k minor), its gradient placed at i and k.
    let (f, g) = value_and_gradient(
        surface,
        a,
        Principal {
            s1: s[i],
            s2: 0.5 * (s[i] + s[k]),
            s3: s[k],
        },
    );
    let mut out = [0.0; 3];
    out[i] = g[0];
    out[k] = g[2];
    (f, out)
}

/// [`Surface::value_and_gradient`], Mohr–Coulomb's with the material's sin φ and cos φ.
pub(super) fn value_and_gradient(surface: &Surface, a: &Angles, s: Principal) -> (f64, [f64; 3]) {
    match *surface {
        Surface::MohrCoulomb { cohesion_pa, .. } => {
            crate::material::mohr_coulomb(s, cohesion_pa, a.mohr_coulomb)
        }
        _ => surface.value_and_gradient(s),
    }
}

/// [`Surface::value`], Mohr–Coulomb's with the material's sin φ and cos φ.
pub(super) fn value(surface: &Surface, a: &Angles, s: Principal) -> f64 {
    match *surface {
        Surface::MohrCoulomb { .. } => value_and_gradient(surface, a, s).0,
        _ => surface.value(s),
    }
}

/// The hydrostatic stress of the surface's apex (Pa, compression positive), if it has one.
pub fn apex_pressure(surface: &Surface) -> Option<f64> {
    match *surface {
        Surface::MohrCoulomb {
            friction_angle_deg,
            cohesion_pa,
        } => {
            let (s, c) = friction_angle_deg.to_radians().sin_cos();
            (s > 1e-12).then(|| -cohesion_pa * c / s)
        }
        Surface::DruckerPrager { slope, cohesion_pa } => {
            (slope > 1e-12).then(|| -cohesion_pa / slope)
        }
        Surface::NonlinearMc { tension_pa, .. } => Some(-tension_pa),
    }
}
