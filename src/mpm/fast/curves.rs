//! A card's elasticity curves laid out for the constitutive lanes
//! ([`super::constitutive`]): the tangent modulus, its integral (the stress of a Hencky
//! strain) and the integral's inverse (the strain of a stress), lane by lane without
//! branches.
//!
//! A card's curve ([`crate::material::Curve`]) is piecewise linear in strain between its
//! knots `x_0 < … < x_{n−1}` with moduli `m_k`, held at its end values outside them. Its
//! integral from 0 (the pressure `P(e_v) = ∫₀^e_v B`, or half the deviatoric stress
//! `S(x)/2 = ∫₀^x μ`, module [`crate::mpm::constitutive::hencky`]) is a quadratic on each
//! piece. So the curve is `n + 1` pieces, each in its own coordinate `t = x − a_j` from its
//! start `a_j`: the value there `I_j = I(a_j)`, the modulus `m_j` and the slope `s_j`
//! (zero on the two ends), with
//!
//! ```text
//!   m(x) = m_j + s_j t,    I(x) = I_j + t (m_j + ½ s_j t)
//! ```
//!
//! and, `I` increasing (positive moduli), the inverse `x = a_j + 2Δ / (m_j + √(m_j² + 2 s_j Δ))`
//! with `Δ = I − I_j`, the root of the quadratic near 0 in the form that does not cancel
//! (the scalar [`crate::material::Curve::integral_inverse`]'s). A lane finds its piece by
//! comparing its strain with each start (or its value with each `I_j`) and selecting the
//! piece's four numbers where it has passed: `4 (n + 1)` selects, no gather, no branch, the
//! same work for every lane. The numbers are worked out once per card, in f64, by the
//! scalar curve's own integral; the lanes evaluate them in their precision (f32 in the
//! kernel: the strains' and stresses' seven digits, as for constant moduli).

use super::lanes::Lane;
use crate::material::Curve;

/// The most knots a curve may have for the lanes (more take the scalar update). A fit
/// writes one knot per test pressure and path; sixteen is four pressures of four paths.
pub(crate) const MAX_KNOTS: usize = 16;
const PIECES: usize = MAX_KNOTS + 1;

/// A curve's pieces (module doc). Each piece is taken from its start on (strain `from`,
/// integral `from_value` there), and written about its `origin`: its start, or 0 on the
/// piece that holds 0, where the integral is 0 and small strains keep their digits (about
/// a start at the first knot, a strain of 1e-6 below a knot at 3e-4 would keep two).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pieces {
    /// The pieces used: knots + 1.
    n: usize,
    from: [f64; PIECES],
    from_value: [f64; PIECES],
    origin: [f64; PIECES],
    value: [f64; PIECES],
    modulus: [f64; PIECES],
    slope: [f64; PIECES],
}

/// One lane vector's piece: origin, value and modulus there, slope.
struct Piece<F> {
    origin: F,
    value: F,
    modulus: F,
    slope: F,
}

impl Pieces {
    /// The pieces of `curve`, if the lanes can take it: 1 to [`MAX_KNOTS`] knots, strictly
    /// increasing and finite, moduli positive and finite (a checked card's are).
    pub(crate) fn of(curve: &Curve) -> Option<Self> {
        let (x, m) = (&curve.strain, &curve.modulus_pa);
        let knots = x.len();
        let usable = (1..=MAX_KNOTS).contains(&knots)
            && m.len() == knots
            && x.iter().all(|v| v.is_finite())
            && m.iter().all(|v| v.is_finite() && *v > 0.0)
            && x.windows(2).all(|w| w[0] < w[1]);
        if !usable {
            return None;
        }
        let mut p = Self {
            n: knots + 1,
            from: [0.0; PIECES],
            from_value: [0.0; PIECES],
            origin: [0.0; PIECES],
            value: [0.0; PIECES],
            modulus: [0.0; PIECES],
            slope: [0.0; PIECES],
        };
        for j in 0..=knots {
            // Piece 0 runs below the first knot, piece `knots` above the last (both flat);
            // piece j between them starts at knot j − 1.
            let k = j.saturating_sub(1).min(knots - 1);
            p.from[j] = x[k];
            p.from_value[j] = curve.integral(x[k]);
            p.slope[j] = if j == 0 || j == knots {
                0.0
            } else {
                (m[k + 1] - m[k]) / (x[k + 1] - x[k])
            };
            let holds_zero = match j {
                0 => 0.0 < x[0],
                j if j == knots => x[knots - 1] <= 0.0,
                j => x[j - 1] <= 0.0 && 0.0 < x[j],
            };
            (p.origin[j], p.value[j], p.modulus[j]) = if holds_zero {
                (0.0, 0.0, curve.at(0.0))
            } else {
                (x[k], p.from_value[j], m[k])
            };
        }
        Some(p)
    }

    /// The piece each lane's `at` has reached, `by` the pieces' thresholds (their starts'
    /// strains or integrals).
    #[inline(always)]
    fn piece<F: Lane>(&self, at: F, by: &[f64; PIECES]) -> Piece<F> {
        let mut p = Piece {
            origin: F::splat(self.origin[0]),
            value: F::splat(self.value[0]),
            modulus: F::splat(self.modulus[0]),
            slope: F::splat(0.0),
        };
        #[allow(clippy::needless_range_loop)] // j indexes five arrays
        for j in 1..self.n {
            let past = F::splat(by[j]).le(at);
            p.origin = F::select(past, F::splat(self.origin[j]), p.origin);
            p.value = F::select(past, F::splat(self.value[j]), p.value);
            p.modulus = F::select(past, F::splat(self.modulus[j]), p.modulus);
            p.slope = F::select(past, F::splat(self.slope[j]), p.slope);
        }
        p
    }

    /// The integral from 0 to `x` and the modulus at `x` ([`Curve::integral`], [`Curve::at`]).
    #[inline(always)]
    pub(crate) fn integral_and_modulus<F: Lane>(&self, x: F) -> (F, F) {
        let p = self.piece(x, &self.from);
        let t = x - p.origin;
        let half = p.slope * 0.5;
        (
            p.value + t * (p.modulus + half * t),
            p.modulus + p.slope * t,
        )
    }

    /// The strain whose integral is `v` ([`Curve::integral_inverse`]).
    #[inline(always)]
    pub(crate) fn integral_inverse<F: Lane>(&self, v: F) -> F {
        let p = self.piece(v, &self.from_value);
        let d = v - p.value;
        let root = (p.modulus * p.modulus + p.slope * d * 2.0)
            .max(F::splat(0.0))
            .sqrt();
        p.origin + d * 2.0 / (p.modulus + root)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpm::fast::lanes::F8;

    fn lanes(f: impl Fn(usize) -> f64) -> F8 {
        F8::from_array(std::array::from_fn(|l| f(l) as f32))
    }

    /// The lanes' integral, modulus and inverse are the scalar curve's to f32's digits, on
    /// every piece and beyond both ends, for a curve starting above zero (a fitted bulk
    /// curve's first knot is the smallest test strain), one through zero, and one knot.
    #[test]
    fn the_pieces_are_the_scalar_curve_to_f32() {
        let curves = [
            Curve {
                strain: vec![3.07e-4, 1.06e-3, 1.45e-3, 2.82e-3, 4.19e-3],
                modulus_pa: vec![1.47e7, 1.59e7, 1.59e7, 1.78e7, 1.81e7],
            },
            Curve {
                strain: vec![-0.002, 0.0, 0.01, 0.03, 0.031],
                modulus_pa: vec![3e6, 5e6, 2e7, 3e7, 1e7],
            },
            Curve {
                strain: vec![1e-3],
                modulus_pa: vec![4e6],
            },
        ];
        for c in &curves {
            let p = Pieces::of(c).unwrap();
            let (lo, hi) = (-0.01, 0.05);
            for round in 0..50 {
                let x = |l: usize| lo + (hi - lo) * (round * 8 + l) as f64 / 400.0;
                let (value, modulus) = p.integral_and_modulus(lanes(x));
                let (value, modulus) = (value.to_array(), modulus.to_array());
                let back = p.integral_inverse(lanes(|l| c.integral(x(l)))).to_array();
                for l in 0..8 {
                    let (xl, v) = (x(l), c.integral(x(l)));
                    // f32 keeps about 6e-8 of each term of the piece's sum: of the value at its
                    // start a, and of the modulus times the distance from a.
                    let a = c
                        .strain
                        .iter()
                        .rev()
                        .find(|k| **k <= xl)
                        .unwrap_or(&c.strain[0]);
                    let m = c.modulus_pa.iter().fold(0f64, |s, m| s.max(*m));
                    let size = c.integral(*a).abs() + m * (xl - a).abs();
                    assert!(
                        (value[l] as f64 - v).abs() <= 3e-7 * size,
                        "I({xl}) {} vs {v}",
                        value[l]
                    );
                    // And of the slope times the strain (rounded to f32 before it is used).
                    let slope = c
                        .strain
                        .windows(2)
                        .zip(c.modulus_pa.windows(2))
                        .fold(0f64, |s, (k, m)| {
                            s.max(((m[1] - m[0]) / (k[1] - k[0])).abs())
                        });
                    let m_size = c.at(xl) + slope * (xl.abs() + (xl - a).abs());
                    assert!(
                        (modulus[l] as f64 - c.at(xl)).abs() <= 3e-7 * m_size,
                        "m({xl}) {} vs {}",
                        modulus[l],
                        c.at(xl)
                    );
                    let room = a.abs() + (xl - a).abs() + size / c.at(xl);
                    assert!(
                        (back[l] as f64 - xl).abs() <= 3e-7 * room,
                        "inverse at {xl}: {}",
                        back[l]
                    );
                }
            }
        }
    }

    /// Curves the lanes cannot take: none, too many knots, knots out of order, a modulus
    /// that is not positive.
    #[test]
    fn curves_the_lanes_cannot_take_are_refused() {
        let of = |strain: Vec<f64>, modulus_pa: Vec<f64>| Pieces::of(&Curve { strain, modulus_pa });
        assert!(of(vec![], vec![]).is_none());
        let many: Vec<f64> = (0..=MAX_KNOTS).map(|k| k as f64 * 1e-3).collect();
        assert!(of(many.clone(), vec![1e7; MAX_KNOTS + 1]).is_none());
        assert!(of(many[..MAX_KNOTS].to_vec(), vec![1e7; MAX_KNOTS]).is_some());
        assert!(of(vec![1e-3, 1e-3], vec![1e7, 2e7]).is_none());
        assert!(of(vec![1e-3, 2e-3], vec![1e7, 0.0]).is_none());
    }
}
