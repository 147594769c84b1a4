//! The yield surfaces a material card names (the paper's supplement E): their functions and
//! gradients, which `fit` fits to yield points and the MPM's return mapping reads.
//!
//! Stresses are **compression-positive principal stresses** `s1 ≥ s2 ≥ s3` (Pa). With the
//! Mohr circle of the extreme principal stresses, centre `m = (s1 + s3)/2`, radius
//! `r = (s1 − s3)/2`:
//!
//! - **Mohr–Coulomb** (friction angle φ, cohesion c):
//!   `f = (s1 − s3) − 2 c cos φ − (s1 + s3) sin φ`, i.e. the circle touches the line
//!   `τ = c + σ_n tan φ`. It ignores s2, so its section in the deviatoric plane is the
//!   irregular hexagon with extension/compression radius ratio `(3 − sin φ)/(3 + sin φ)`;
//!   apex at `p = −c / tan φ` (tension).
//! - **Drucker–Prager**, matched to Mohr–Coulomb on the compression meridian:
//!   `f = q − M p − k`, `M = 6 sin φ / (3 − sin φ)`, `k = 6 c cos φ / (3 − sin φ)`, with
//!   `p = (s1 + s2 + s3)/3`, `q = sqrt(½[(s1−s2)² + (s2−s3)² + (s3−s1)²])`; a circle in the
//!   deviatoric plane, apex at `p = −k / M`.
//! - **Nonlinear Mohr–Coulomb "F"** (interlocking grains): the concave Mohr envelope
//!   `τ(σ_n) = A (σ_n + T)^b`, `A > 0`, tensile intercept `T ≥ 0`, `½ ≤ b ≤ 1`. A state
//!   yields when its circle (m, r) reaches the envelope. With `u = σ* + T` the tangency point,
//!   the circle tangent there has
//!   `m(u) = u − T + A² b u^(2b−1)` and `R(u) = A u^b sqrt(1 + A² b² u^(2b−2))`;
//!   for `b ≥ ½`, `m(u)` increases with u, so every centre `m > m(0⁺)` has one tangent circle
//!   of radius `R_env(m)`. The yield function is `f = r − R_env(m)` there. The envelope meets
//!   τ = 0 at the tensile point σ_n = −T (the apex: isotropic tension T); for b = ½ it is
//!   vertical there and `m(0⁺) = −T + A²/2`, so circles centred in (−T, m(0⁺)] are bounded by
//!   the vertical tangent, `f = r − (m + T)`; for centres at or below −T, f is the distance to
//!   (−T, 0) in the Mohr plane. So f > 0 outside, = 0 on, < 0 inside. Its
//!   gradient in (s1, s2, s3) is `(½(1 − R'), 0, ½(−1 − R'))` with `R' = dR_env/dm =
//!   (dR/du)/(dm/du)`. For b = 1 it is Mohr–Coulomb with `tan φ' = A` on τ–σ_n, i.e. the circle
//!   touching `τ = A (σ_n + T)`: `sin φ = A / sqrt(1 + A²)`, `c = A T`. The apex (isotropic
//!   tension of T for b > ½) is where the MPM return mapping sends states beyond it.

use serde::{Deserialize, Serialize};

/// The Mohr–Coulomb yield function and its gradient in (s1, s2, s3), given (sin φ, cos φ)
/// (the MPM works them out once per material).
#[inline]
pub fn mohr_coulomb(s: Principal, cohesion_pa: f64, (sn, cs): (f64, f64)) -> (f64, [f64; 3]) {
    let f = (s.s1 - s.s3) - 2.0 * cohesion_pa * cs - (s.s1 + s.s3) * sn;
    (f, mohr_coulomb_planes(sn)[0])
}

/// The gradients of the Mohr–Coulomb function `(s_i − s_k) − (s_i + s_k) sin φ` of the pairs
/// (major, minor), (major, middle) and (middle, minor), in sorted principal stresses: the
/// main plane and the two planes met at its compression and extension edges. With sin ψ for
/// sin φ, the flow directions of the plastic potential.
#[inline]
pub fn mohr_coulomb_planes(sin: f64) -> [[f64; 3]; 3] {
    let (a, b) = (1.0 - sin, -1.0 - sin);
    [[a, 0.0, b], [a, b, 0.0], [0.0, a, b]]
}

/// A yield point in compression-positive principal stresses, s1 ≥ s2 ≥ s3 (Pa).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Principal {
    pub s1: f64,
    pub s2: f64,
    pub s3: f64,
}

impl Principal {
    /// Sorted from any three values.
    pub fn sorted(mut v: [f64; 3]) -> Self {
        v.sort_by(|a, b| b.total_cmp(a));
        Self {
            s1: v[0],
            s2: v[1],
            s3: v[2],
        }
    }
    pub fn p(&self) -> f64 {
        (self.s1 + self.s2 + self.s3) / 3.0
    }
    pub fn q(&self) -> f64 {
        let (a, b, c) = (self.s1 - self.s2, self.s2 - self.s3, self.s3 - self.s1);
        (0.5 * (a * a + b * b + c * c)).sqrt()
    }
    /// The state at mean stress `p`, deviatoric stress `q` and Lode angle `lode_deg`
    /// (−30 compression, 30 extension): `s_k = p + ⅔ q cos(ω − 2πk/3)`, ω = θ + 30°.
    pub fn from_pq_lode(p: f64, q: f64, lode_deg: f64) -> Self {
        let w = (lode_deg + 30.0).to_radians();
        let t = 2.0 * std::f64::consts::PI / 3.0;
        Self::sorted([
            p + 2.0 / 3.0 * q * w.cos(),
            p + 2.0 / 3.0 * q * (w - t).cos(),
            p + 2.0 / 3.0 * q * (w + t).cos(),
        ])
    }
}

/// The three models.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum Surface {
    MohrCoulomb {
        friction_angle_deg: f64,
        cohesion_pa: f64,
    },
    DruckerPrager {
        /// q = slope p + cohesion_pa at yield.
        slope: f64,
        cohesion_pa: f64,
    },
    NonlinearMc {
        /// τ = a_pa (σ_n + tension_pa)^exponent, τ and σ_n in Pa (a in Pa^(1−b)).
        a: f64,
        tension_pa: f64,
        exponent: f64,
    },
}

impl Surface {
    pub fn name(&self) -> &'static str {
        match self {
            Self::MohrCoulomb { .. } => "mohr_coulomb",
            Self::DruckerPrager { .. } => "drucker_prager",
            Self::NonlinearMc { .. } => "nonlinear_mc",
        }
    }

    /// Drucker–Prager matched to a Mohr–Coulomb surface on the compression meridian.
    pub fn matched_drucker_prager(friction_angle_deg: f64, cohesion_pa: f64) -> Self {
        let (s, c) = friction_angle_deg.to_radians().sin_cos();
        Self::DruckerPrager {
            slope: 6.0 * s / (3.0 - s),
            cohesion_pa: 6.0 * cohesion_pa * c / (3.0 - s),
        }
    }

    /// The yield function (Pa), negative inside, zero on, positive outside (module doc).
    pub fn value(&self, s: Principal) -> f64 {
        match *self {
            // The same value as `value_and_gradient` gives, without the gradient's divisions
            // (the MPM's elastic test asks every particle every step).
            Self::DruckerPrager { slope, cohesion_pa } => s.q() - slope * s.p() - cohesion_pa,
            _ => self.value_and_gradient(s).0,
        }
    }

    /// The yield function and its gradient in (s1, s2, s3).
    pub fn value_and_gradient(&self, s: Principal) -> (f64, [f64; 3]) {
        match *self {
            Self::MohrCoulomb {
                friction_angle_deg,
                cohesion_pa,
            } => mohr_coulomb(s, cohesion_pa, friction_angle_deg.to_radians().sin_cos()),
            Self::DruckerPrager { slope, cohesion_pa } => {
                let q = s.q();
                let f = q - slope * s.p() - cohesion_pa;
                let p = s.p();
                let dq = if q > 0.0 {
                    [
                        1.5 * (s.s1 - p) / q,
                        1.5 * (s.s2 - p) / q,
                        1.5 * (s.s3 - p) / q,
                    ]
                } else {
                    [0.0; 3]
                };
                (f, dq.map(|d| d - slope / 3.0))
            }
            Self::NonlinearMc {
                a,
                tension_pa,
                exponent,
            } => {
                let env = Envelope {
                    a,
                    t: tension_pa,
                    b: exponent,
                };
                let m = 0.5 * (s.s1 + s.s3);
                let r = 0.5 * (s.s1 - s.s3);
                let (f, df_dm, df_dr) = env.yield_mr(m, r);
                (f, [0.5 * (df_dr + df_dm), 0.0, 0.5 * (df_dm - df_dr)])
            }
        }
    }

    /// The normalised residual `f / ‖∇f‖`, Pa.
    pub fn distance(&self, s: Principal) -> f64 {
        let (f, g) = self.value_and_gradient(s);
        let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        if n > 0.0 { f / n } else { f }
    }

    /// The radius ‖s − p I‖ (Pa) of the surface's section at mean stress `p` in the direction of
    /// Lode angle `lode_deg`; None if the section is empty (p beyond the apex).
    pub fn deviatoric_radius(&self, p: f64, lode_deg: f64) -> Option<f64> {
        // ‖s − pI‖ = sqrt(2/3) q.
        let at = |rho: f64| self.value(Principal::from_pq_lode(p, rho * 1.5f64.sqrt(), lode_deg));
        if at(0.0) >= 0.0 {
            return None;
        }
        let mut hi = p.abs().max(1.0);
        let mut n = 0;
        while at(hi) < 0.0 {
            hi *= 2.0;
            n += 1;
            if n > 200 {
                return None;
            }
        }
        let mut lo = 0.0;
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if at(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-12 * hi {
                break;
            }
        }
        Some(0.5 * (lo + hi))
    }
}

/// The F envelope τ = A (σ_n + T)^b (module doc).
#[derive(Debug, Clone, Copy)]
struct Envelope {
    a: f64,
    t: f64,
    b: f64,
}

impl Envelope {
    /// Centre and radius of the circle tangent at u = σ* + T, with their u-derivatives.
    fn circle(&self, u: f64) -> (f64, f64, f64, f64) {
        let Envelope { a, t, b } = *self;
        // One power, u^b; the others are it over powers of u (each `powf` was about a
        // tenth of a Mohr–Coulomb return's time).
        let ub = u.powf(b);
        let ub1 = ub / u;
        let m = u - t + a * a * b * ub * ub1;
        let dm = 1.0 + a * a * b * (2.0 * b - 1.0) * ub1 * ub1;
        let tau = a * ub;
        let slope = a * b * ub1;
        let s = (1.0 + slope * slope).sqrt();
        let r = tau * s;
        // dR/du = τ' s + τ (slope slope') / s, slope' = a b (b−1) u^(b−2)
        let dslope = a * b * (b - 1.0) * ub1 / u;
        let dr = slope * s + tau * slope * dslope / s;
        (m, r, dm, dr)
    }

    /// The circle at the apex (u → 0⁺).
    fn apex(&self) -> (f64, f64) {
        if self.b > 0.5 + 1e-12 {
            (-self.t, 0.0)
        } else {
            let h = 0.5 * self.a * self.a;
            (-self.t + h, h)
        }
    }

    /// f(m, r) with ∂f/∂m and ∂f/∂r.
    fn yield_mr(&self, m: f64, r: f64) -> (f64, f64, f64) {
        let (m0, _) = self.apex();
        if m <= -self.t {
            // Beyond the tensile point (−T, 0): the distance to it.
            let (dm, dr) = (m + self.t, r);
            let d = (dm * dm + dr * dr).sqrt();
            return if d > 0.0 {
                (d, dm / d, dr / d)
            } else {
                (0.0, -1.0, 0.0)
            };
        }
        if m <= m0 {
            // b = ½: the envelope is vertical at −T; circles there touch it at (−T, 0).
            return (r - (m + self.t), -1.0, 1.0);
        }
        if self.b == 1.0 {
            // The straight envelope (Mohr–Coulomb, where a fit's exponent often stops):
            // m(u) = u (1 + A²) − T is solved at once.
            let u = (m + self.t) / (1.0 + self.a * self.a);
            let (_, renv, dm, dr) = self.circle(u);
            return (r - renv, -(dr / dm), 1.0);
        }
        // Solve m(u) = m: m(u) is increasing for b ≥ ½; bracket, then Newton with bisection.
        // m(u) is the sum of u − T and A² b u^(2b−1) (both increasing), so the root is at
        // most where either term alone reaches m: u = m + T (the first, large u) and
        // u = ((m + T)/(A² b))^(1/(2b−1)) (the second, small u). Newton starts from the
        // smaller: m(u) is concave (b ≤ 1), so the first step lands left of the root and the
        // rest climb to it. (From half the first bound, low pressures' steps left the
        // bracket and bisected: 8 circles a solve, at A = 2.55, b = 0.8.)
        let mut lo = 0.0f64;
        let w = m + self.t;
        let e = 2.0 * self.b - 1.0;
        let small_u = if e > 1e-12 {
            (w / (self.a * self.a * self.b)).powf(1.0 / e)
        } else {
            f64::INFINITY
        };
        let mut hi = w.min(small_u).max(1e-300);
        let mut at = self.circle(hi);
        while at.0 < m {
            lo = hi;
            hi *= 2.0;
            at = self.circle(hi);
        }
        let mut u = hi;
        for _ in 0..200 {
            let (mu, _, dm, _) = at;
            if mu < m {
                lo = u;
            } else {
                hi = u;
            }
            let next = u - (mu - m) / dm;
            // Inclusive: a root hit exactly (next = u = hi) is Newton's and ends the loop;
            // excluded, it bisected away from it and back, ~18 more circles.
            let newton = next >= lo && next <= hi && dm > 0.0;
            let step = (next - u).abs();
            u = if newton { next } else { 0.5 * (lo + hi) };
            // Converged when the bracket closes or Newton's step does: Newton may land on the
            // root from one side for ever (b = 1: m(u) is linear), leaving the bracket open.
            if (hi - lo) <= 1e-14 * hi || (newton && step <= 1e-15 * u) {
                break;
            }
            at = self.circle(u);
        }
        let (_, renv, dm, dr) = self.circle(u);
        (r - renv, -(dr / dm), 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The straight F envelope's closed form (b = 1) is the iterative solution's limit: at
    /// b = 1 − 1e-9 the value and gradient agree to 1e-6 of the stress.
    #[test]
    fn the_straight_f_envelope_in_closed_form_is_the_iterations_limit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let f = |b: f64| Surface::NonlinearMc {
            a: 0.6,
            tension_pa: 800.0,
            exponent: b,
        };
        for _ in 0..1000 {
            let s = Principal::sorted([0.0; 3].map(|_| rng.random_range(-5e2..1e5)));
            let (exact, ge) = f(1.0).value_and_gradient(s);
            let (near, gn) = f(1.0 - 1e-9).value_and_gradient(s);
            assert!(
                (exact - near).abs() <= 1e-6 * s.s1.abs().max(1e3),
                "{s:?}: {exact} {near}"
            );
            for k in 0..3 {
                assert!((ge[k] - gn[k]).abs() <= 1e-6, "{s:?}: {ge:?} {gn:?}");
            }
        }
    }

    /// `value` is `value_and_gradient`'s value, bit for bit, on every surface.
    #[test]
    fn the_value_alone_is_the_value_with_the_gradient() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for surface in [
            Surface::MohrCoulomb {
                friction_angle_deg: 33.0,
                cohesion_pa: 2e3,
            },
            Surface::matched_drucker_prager(30.0, 1e3),
            Surface::NonlinearMc {
                a: 2.0,
                tension_pa: 500.0,
                exponent: 0.9,
            },
        ] {
            for _ in 0..1000 {
                let s = Principal::sorted([0.0; 3].map(|_| rng.random_range(-1e4..1e5)));
                let (f, _) = surface.value_and_gradient(s);
                assert_eq!(surface.value(s).to_bits(), f.to_bits(), "{surface:?} {s:?}");
            }
        }
    }
}
