//! The F surface's envelope tabulated once per card for the constitutive lanes
//! ([`super::constitutive`]): the radius `R_env(m)` of the yield circle centred at `m`
//! (`material::surface`: the circle tangent to `τ = A (σ_n + T)^b`).
//!
//! The scalar update solves `m(u) = m` for the tangency point u by Newton, about five powers
//! a yield value. For given A, T and b, `R_env` is a function of one variable, smooth for
//! `m > −T` and close to a power of `m + T` at either end (`R ≈ A (m + T)^b` for large
//! stresses). So it is tabulated in `z = ln(m + T)`: uniform knots in z, at each the exact
//! R and slope `dR/dz = (m + T) R′` (from the scalar surface's value and gradient at
//! `r = 0`), and on each interval the cubic Hermite interpolant
//! `R = a0 + a1 t + a2 t² + a3 t³`, `t ∈ [0, 1)` (over an interval R changes by about 5%:
//! the interpolation error is under 1e-7 of R; the coefficients are f32, 6e-8 of R). The
//! lanes take `z` by their `ln` (in f32 it is rounded to about 5e-7 at scene pressures,
//! z ≈ 9, which moves R by b times that) and the interval's four coefficients by index,
//! lane by lane.

use crate::material::{Principal, Surface};

/// Intervals of the table, over `m + T` from [`LOWEST_PA`] to [`HIGHEST_PA`].
pub(crate) const INTERVALS: usize = 512;
/// The smallest `m + T` tabulated, Pa; below it (and above [`HIGHEST_PA`]) the lanes hand
/// the particle to the scalar update.
pub(crate) const LOWEST_PA: f64 = 1e-3;
pub(crate) const HIGHEST_PA: f64 = 1e10;

/// The tabulated envelope (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct EnvelopeTable {
    pub z0: f64,
    pub inv_h: f64,
    /// Each interval's cubic in t, lowest power first.
    pub coefficients: [[f32; 4]; INTERVALS],
}

impl EnvelopeTable {
    /// The table of `surface` (F with ½ < b < 1 and A > 0; None otherwise).
    pub(crate) fn of(surface: &Surface) -> Option<Self> {
        let Surface::NonlinearMc {
            a,
            tension_pa,
            exponent,
        } = *surface
        else {
            return None;
        };
        if !(exponent > 0.5 && exponent < 1.0 && a > 0.0 && a.is_finite()) {
            return None;
        }
        let z0 = LOWEST_PA.ln();
        let h = (HIGHEST_PA.ln() - z0) / INTERVALS as f64;
        // R and dR/dz at knot k.
        let knot = |k: usize| {
            let x = (z0 + h * k as f64).exp();
            let m = x - tension_pa;
            let (f, g) = surface.value_and_gradient(Principal {
                s1: m,
                s2: m,
                s3: m,
            });
            // At r = 0, f = −R_env and ∂f/∂m = g1 + g3 = −R′.
            let (r, dr) = (-f, -(g[0] + g[2]));
            (r, x * dr)
        };
        let mut coefficients = [[0f32; 4]; INTERVALS];
        let mut left = knot(0);
        for (k, c) in coefficients.iter_mut().enumerate() {
            let right = knot(k + 1);
            let ((w0, d0), (w1, d1)) = (left, right);
            let finite = [w0, w1, d0, d1].iter().all(|v| v.is_finite());
            if !(finite && w0 > 0.0) {
                return None;
            }
            *c = [
                w0 as f32,
                (h * d0) as f32,
                (3.0 * (w1 - w0) - 2.0 * h * d0 - h * d1) as f32,
                (2.0 * (w0 - w1) + h * d0 + h * d1) as f32,
            ];
            left = right;
        }
        Some(Self {
            z0,
            inv_h: 1.0 / h,
            coefficients,
        })
    }

    /// `R_env` at `x = m + T` in f64 by the table (the lanes' arithmetic in f64, for the
    /// test), or None outside it.
    #[cfg(test)]
    fn radius(&self, x: f64) -> Option<f64> {
        if !(LOWEST_PA..HIGHEST_PA).contains(&x) {
            return None;
        }
        let s = (x.ln() - self.z0) * self.inv_h;
        let k = (s.floor() as usize).min(INTERVALS - 1);
        let t = s - k as f64;
        let [a0, a1, a2, a3] = self.coefficients[k].map(f64::from);
        Some(a0 + t * (a1 + t * (a2 + t * a3)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table is the scalar envelope to 2e-7 of the radius over its whole range (f32
    /// coefficients, 6e-8 each), for interlocking grains' exponents.
    #[test]
    fn the_table_is_the_envelope() {
        for (a, tension_pa, exponent) in [(2.55, 0.0, 0.8), (20.0, 1e4, 0.7), (0.6, 800.0, 0.95)] {
            let surface = Surface::NonlinearMc {
                a,
                tension_pa,
                exponent,
            };
            let table = EnvelopeTable::of(&surface).unwrap();
            let mut worst = 0f64;
            for i in 0..20_000 {
                let x = (LOWEST_PA.ln() + (HIGHEST_PA / LOWEST_PA).ln() * (i as f64 + 0.37) / 2e4)
                    .exp();
                let m = x - tension_pa;
                let exact = -surface.value(Principal {
                    s1: m,
                    s2: m,
                    s3: m,
                });
                let got = table.radius(x).unwrap();
                worst = worst.max((got - exact).abs() / exact);
            }
            println!("{surface:?}: worst relative error {worst:e}");
            assert!(worst < 2e-7, "{surface:?}: {worst:e}");
        }
    }

    /// Only F with ½ < b < 1 has a table (b = 1 is Mohr–Coulomb's kernel; b = ½ has a
    /// vertical envelope at −T).
    #[test]
    fn only_curved_envelopes_have_a_table() {
        let f = |b: f64| Surface::NonlinearMc {
            a: 1.0,
            tension_pa: 0.0,
            exponent: b,
        };
        assert!(EnvelopeTable::of(&f(0.8)).is_some());
        assert!(EnvelopeTable::of(&f(1.0)).is_none());
        assert!(EnvelopeTable::of(&f(0.5)).is_none());
        assert!(EnvelopeTable::of(&Surface::matched_drucker_prager(30.0, 0.0)).is_none());
    }
}
