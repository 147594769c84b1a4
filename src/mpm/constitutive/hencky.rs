//! Hencky (logarithmic) hyperelasticity in principal values.
//!
//! Compression positive here: principal strains `e_i = −ε_i` (ε = ln σ of F_E), volumetric
//! strain `e_v = Σ e_i`, deviatoric `d = e − e_v/3`. With the card's tangent bulk modulus
//! `B(e_v)` and shear modulus `μ(‖d‖)` the principal Kirchhoff stresses are
//!
//! ```text
//!   s_i = P(e_v) + S(‖d‖) d_i / ‖d‖,    P(e_v) = ∫₀^e_v B,    S(x) = ∫₀^x 2μ
//! ```
//!
//! (constant moduli: `s = B e_v + 2μ d`, the usual Hencky law). The energy density is
//! `∫P de_v + ∫S d‖d‖`, so the law is hyperelastic; `P` and `S` increase, so it inverts
//! ([`Elastic::strain`]): on each piece of a table the integral is a quadratic, solved in
//! closed form. Tables are held at their end values outside
//! their range (`material::elasticity`), so a stretched (e_v < 0) packing has the smallest bulk
//! modulus measured.

use crate::material::Curve;
use crate::material::Elasticity;

/// The elastic law of a material.
#[derive(Debug, Clone, PartialEq)]
pub enum Elastic {
    Constant { bulk_pa: f64, shear_pa: f64 },
    Curves { bulk: Curve, shear: Curve },
}

impl Elastic {
    pub fn from_card(e: &Elasticity) -> Self {
        match (
            &e.bulk_curve,
            &e.shear_curve,
            e.bulk_modulus_pa,
            e.shear_modulus_pa,
        ) {
            (Some(b), Some(s), _, _) => Self::Curves {
                bulk: b.clone(),
                shear: s.clone(),
            },
            (_, _, Some(b), Some(s)) => Self::Constant {
                bulk_pa: b,
                shear_pa: s,
            },
            _ => unreachable!("a checked card has moduli"),
        }
    }

    /// Largest bulk and shear moduli (the time step's), Pa.
    pub fn max_moduli(&self) -> (f64, f64) {
        match self {
            Self::Constant { bulk_pa, shear_pa } => (*bulk_pa, *shear_pa),
            Self::Curves { bulk, shear } => (
                bulk.modulus_pa.iter().copied().fold(0.0, f64::max),
                shear.modulus_pa.iter().copied().fold(0.0, f64::max),
            ),
        }
    }

    /// Tangent moduli (B, μ) at compression-positive principal strains `e`.
    pub fn moduli(&self, e: [f64; 3]) -> (f64, f64) {
        match self {
            Self::Constant { bulk_pa, shear_pa } => (*bulk_pa, *shear_pa),
            Self::Curves { bulk, shear } => {
                let ev = e[0] + e[1] + e[2];
                let d = e.map(|x| x - ev / 3.0);
                let nd = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                (bulk.at(ev), shear.at(nd))
            }
        }
    }

    fn pressure(&self, ev: f64) -> f64 {
        match self {
            Self::Constant { bulk_pa, .. } => bulk_pa * ev,
            Self::Curves { bulk, .. } => bulk.integral(ev),
        }
    }

    fn deviatoric(&self, nd: f64) -> f64 {
        match self {
            Self::Constant { shear_pa, .. } => 2.0 * shear_pa * nd,
            Self::Curves { shear, .. } => 2.0 * shear.integral(nd),
        }
    }

    /// Compression-positive principal stresses of compression-positive principal strains.
    pub fn stress(&self, e: [f64; 3]) -> [f64; 3] {
        let ev = e[0] + e[1] + e[2];
        let d = e.map(|x| x - ev / 3.0);
        let nd = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let p = self.pressure(ev);
        let s = match self {
            // S(x)/x is 2μ: no division, no rounding of (2μ x)/x.
            Self::Constant { shear_pa, .. } => 2.0 * shear_pa,
            Self::Curves { .. } if nd > 0.0 => self.deviatoric(nd) / nd,
            Self::Curves { .. } => 0.0,
        };
        d.map(|di| p + s * di)
    }

    /// The strains of compression-positive principal stresses (the inverse of [`Self::stress`]).
    pub fn strain(&self, s: [f64; 3]) -> [f64; 3] {
        let p = (s[0] + s[1] + s[2]) / 3.0;
        let d = s.map(|x| x - p);
        let ns = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let (ev, nd) = match self {
            Self::Constant { bulk_pa, shear_pa } => (p / bulk_pa, ns / (2.0 * shear_pa)),
            // P = ∫B and S = 2∫μ inverted in closed form ([`Curve::integral_inverse`]).
            Self::Curves { bulk, shear } => (
                bulk.integral_inverse(p),
                if ns > 0.0 {
                    shear.integral_inverse(0.5 * ns).max(0.0)
                } else {
                    0.0
                },
            ),
        };
        let k = if ns > 0.0 { nd / ns } else { 0.0 };
        d.map(|di| ev / 3.0 + k * di)
    }

    /// Elastic energy density of compression-positive principal strains, J/m3.
    pub fn energy(&self, e: [f64; 3]) -> f64 {
        let ev = e[0] + e[1] + e[2];
        let d = e.map(|x| x - ev / 3.0);
        let nd = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        match self {
            Self::Constant { bulk_pa, shear_pa } => 0.5 * bulk_pa * ev * ev + shear_pa * nd * nd,
            Self::Curves { .. } => {
                // ∫ P de_v + ∫ S dx by the trapezoid rule on 64 intervals.
                let n = 64;
                let trap = |f: &dyn Fn(f64) -> f64, x: f64| {
                    (0..n)
                        .map(|k| {
                            let (a, b) = (x * k as f64 / n as f64, x * (k + 1) as f64 / n as f64);
                            0.5 * (f(a) + f(b)) * (b - a)
                        })
                        .sum::<f64>()
                };
                trap(&|x| self.pressure(x), ev) + trap(&|x| self.deviatoric(x), nd)
            }
        }
    }
}
