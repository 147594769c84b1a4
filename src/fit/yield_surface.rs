//! Yield surfaces fitted to yield points (DESIGN.md stage 3; the paper's supplement E).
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
//!
//! Fits minimise the Huber loss of the normalised residual `f / ‖∇f‖` (Pa, the distance to
//! the surface for a planar face) by Levenberg–Marquardt, the Huber scale 1.345 times the
//! residuals' median absolute deviation. Confidence intervals (95%) are percentiles of a
//! bootstrap over the yield points (one point per test, so resampling points resamples
//! tests). Fit quality uses the same residual for every model: RMS (Pa and relative to the
//! mean p), R² against the constant-q model, and AIC = n ln(RSS/n) + 2k.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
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
        let m = u - t + a * a * b * u.powf(2.0 * b - 1.0);
        let dm = 1.0 + a * a * b * (2.0 * b - 1.0) * u.powf(2.0 * b - 2.0);
        let tau = a * u.powf(b);
        let slope = a * b * u.powf(b - 1.0);
        let s = (1.0 + slope * slope).sqrt();
        let r = tau * s;
        // dR/du = τ' s + τ (slope slope') / s, slope' = a b (b−1) u^(b−2)
        let dslope = a * b * (b - 1.0) * u.powf(b - 2.0);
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
        // Solve m(u) = m: m(u) is increasing for b ≥ ½; bracket, then Newton with bisection.
        let mut lo = 0.0f64;
        let mut hi = (m + self.t).max(1e-300);
        while self.circle(hi).0 < m {
            hi *= 2.0;
        }
        let mut u = 0.5 * hi;
        for _ in 0..200 {
            let (mu, _, dm, _) = self.circle(u);
            if mu < m {
                lo = u;
            } else {
                hi = u;
            }
            let next = u - (mu - m) / dm;
            u = if next > lo && next < hi && dm > 0.0 {
                next
            } else {
                0.5 * (lo + hi)
            };
            if (hi - lo) <= 1e-14 * hi {
                break;
            }
        }
        let (_, renv, dm, dr) = self.circle(u);
        (r - renv, -(dr / dm), 1.0)
    }
}

/// Fit quality (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    pub points: usize,
    pub parameters: usize,
    pub rms_pa: f64,
    /// RMS over the mean pressure of the points.
    pub rms_relative: f64,
    pub r_squared: f64,
    pub aic: f64,
}

/// A parameter with its 95% bootstrap interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub name: String,
    pub value: f64,
    pub ci95: [f64; 2],
}

/// A fitted model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub surface: Surface,
    pub parameters: Vec<Estimate>,
    pub quality: Quality,
}

/// Why a fit cannot be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FitError {
    #[error("{model} needs at least {needed} yield points, got {got}")]
    TooFew {
        model: &'static str,
        needed: usize,
        got: usize,
    },
    #[error("yield point {index} is not finite: {s1} {s2} {s3}")]
    NotFinite {
        index: usize,
        s1: f64,
        s2: f64,
        s3: f64,
    },
}

/// Which model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    MohrCoulomb,
    DruckerPrager,
    NonlinearMc,
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Self::MohrCoulomb => "mohr_coulomb",
            Self::DruckerPrager => "drucker_prager",
            Self::NonlinearMc => "nonlinear_mc",
        }
    }
    /// Free parameters (Drucker–Prager is matched to the Mohr–Coulomb fit: its two).
    pub fn parameters(self) -> usize {
        match self {
            Self::MohrCoulomb | Self::DruckerPrager => 2,
            Self::NonlinearMc => 3,
        }
    }
    /// Fewest points a fit needs (one more than the parameters, so a residual remains).
    pub fn min_points(self) -> usize {
        self.parameters() + 1
    }
}

/// Parameters of a model as a vector, for the optimiser.
fn surface_of(model: Model, x: &[f64]) -> Surface {
    match model {
        Model::MohrCoulomb | Model::DruckerPrager => {
            let mc = Surface::MohrCoulomb {
                friction_angle_deg: x[0].clamp(0.0, 89.9),
                cohesion_pa: x[1],
            };
            if model == Model::MohrCoulomb {
                mc
            } else {
                Surface::matched_drucker_prager(x[0].clamp(0.0, 89.9), x[1])
            }
        }
        Model::NonlinearMc => Surface::NonlinearMc {
            a: x[0].abs().max(1e-300),
            tension_pa: x[1].max(0.0),
            exponent: x[2].clamp(0.5, 1.0),
        },
    }
}

fn names(model: Model) -> Vec<&'static str> {
    match model {
        Model::MohrCoulomb => vec!["friction_angle_deg", "cohesion_pa"],
        Model::DruckerPrager => vec!["slope", "cohesion_pa"],
        Model::NonlinearMc => vec!["a", "tension_pa", "exponent"],
    }
}

/// The reported parameters of a surface.
fn reported(s: &Surface) -> Vec<f64> {
    match *s {
        Surface::MohrCoulomb {
            friction_angle_deg,
            cohesion_pa,
        } => vec![friction_angle_deg, cohesion_pa],
        Surface::DruckerPrager { slope, cohesion_pa } => vec![slope, cohesion_pa],
        Surface::NonlinearMc {
            a,
            tension_pa,
            exponent,
        } => vec![a, tension_pa, exponent],
    }
}

/// Linear Mohr–Coulomb by least squares of (s1 − s3) on (s1 + s3): the starting point.
fn mc_linear(points: &[Principal]) -> Vec<f64> {
    let n = points.len() as f64;
    let xs: Vec<f64> = points.iter().map(|s| s.s1 + s.s3).collect();
    let ys: Vec<f64> = points.iter().map(|s| s.s1 - s.s3).collect();
    let xm = xs.iter().sum::<f64>() / n;
    let ym = ys.iter().sum::<f64>() / n;
    let sxx: f64 = xs.iter().map(|x| (x - xm).powi(2)).sum();
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - xm) * (y - ym)).sum();
    let slope = if sxx > 0.0 {
        (sxy / sxx).clamp(0.0, 0.999)
    } else {
        (ym / xm).clamp(0.0, 0.999)
    };
    let intercept = ym - slope * xm;
    let phi = slope.asin();
    vec![phi.to_degrees(), intercept / (2.0 * phi.cos())]
}

/// Huber-weighted Levenberg–Marquardt on the normalised residuals, numerical Jacobian.
fn minimise(model: Model, points: &[Principal], x0: Vec<f64>) -> Vec<f64> {
    let residuals = |x: &[f64]| -> Vec<f64> {
        let s = surface_of(model, x);
        points.iter().map(|p| s.distance(*p)).collect()
    };
    let k = x0.len();
    let mut x = x0;
    let mut lambda = 1e-3;
    let scale_of = |r: &[f64]| {
        let mut a: Vec<f64> = r.iter().map(|v| v.abs()).collect();
        a.sort_by(f64::total_cmp);
        let mad = a[a.len() / 2] / 0.6745;
        1.345 * mad.max(1e-9)
    };
    let loss = |r: &[f64], c: f64| -> f64 {
        r.iter()
            .map(|v| {
                let a = v.abs();
                if a <= c {
                    0.5 * a * a
                } else {
                    c * (a - 0.5 * c)
                }
            })
            .sum()
    };
    for _ in 0..200 {
        let r = residuals(&x);
        let c = scale_of(&r);
        let w: Vec<f64> = r
            .iter()
            .map(|v| if v.abs() <= c { 1.0 } else { c / v.abs() })
            .collect();
        // Jacobian by central differences.
        let mut jac = vec![vec![0.0; k]; r.len()];
        for j in 0..k {
            let h = 1e-6 * x[j].abs().max(1e-3);
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[j] += h;
            xm[j] -= h;
            let (rp, rm) = (residuals(&xp), residuals(&xm));
            for i in 0..r.len() {
                jac[i][j] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let mut jtj = vec![vec![0.0; k]; k];
        let mut jtr = vec![0.0; k];
        for i in 0..r.len() {
            for a in 0..k {
                jtr[a] += w[i] * jac[i][a] * r[i];
                for b in 0..k {
                    jtj[a][b] += w[i] * jac[i][a] * jac[i][b];
                }
            }
        }
        let current = loss(&r, c);
        let mut improved = false;
        for _ in 0..20 {
            let mut m = jtj.clone();
            for (a, row) in m.iter_mut().enumerate() {
                row[a] += lambda * jtj[a][a].max(1e-30);
            }
            let Some(dx) = solve(m, jtr.iter().map(|v| -v).collect()) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = x.iter().zip(&dx).map(|(a, b)| a + b).collect();
            // Keep parameters in their domain (the clamps of surface_of).
            let trial = params_of_clamped(model, &trial);
            if loss(&residuals(&trial), c) < current {
                let step: f64 = dx
                    .iter()
                    .zip(&x)
                    .map(|(d, v)| (d / v.abs().max(1e-3)).abs())
                    .fold(0.0, f64::max);
                x = trial;
                lambda = (lambda * 0.3).max(1e-12);
                improved = step > 1e-10;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    x
}

fn params_of_clamped(model: Model, x: &[f64]) -> Vec<f64> {
    match model {
        Model::MohrCoulomb | Model::DruckerPrager => vec![x[0].clamp(0.0, 89.9), x[1]],
        Model::NonlinearMc => vec![x[0].abs().max(1e-300), x[1].max(0.0), x[2].clamp(0.5, 1.0)],
    }
}

/// Solve a small dense system by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        let pivot_row = a[col].clone();
        for row in col + 1..n {
            let f = a[row][col] / pivot_row[col];
            for (v, p) in a[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *v -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Fit without intervals: the best surface of `model`.
pub fn fit_point(model: Model, points: &[Principal]) -> Surface {
    let mc = minimise(Model::MohrCoulomb, points, mc_linear(points));
    match model {
        Model::MohrCoulomb | Model::DruckerPrager => surface_of(model, &mc),
        Model::NonlinearMc => {
            // Start from the Mohr–Coulomb fit as an F surface with b = 1 (module doc):
            // tan φ' = A with sin φ = A / sqrt(1 + A²), T = c / A; and from a curved start.
            let phi = mc[0].to_radians();
            let a = phi.tan();
            let t = (mc[1] / a.max(1e-9)).max(0.0);
            let starts = [
                vec![a, t, 1.0],
                params_of_clamped(Model::NonlinearMc, &[a, t.max(1.0), 0.75]),
            ];
            let mut best: Option<(f64, Vec<f64>)> = None;
            for s in starts {
                let s = match minimise(Model::NonlinearMc, points, s.clone()) {
                    x if x.iter().all(|v| v.is_finite()) => x,
                    _ => s,
                };
                let surf = surface_of(model, &s);
                let rss: f64 = points.iter().map(|p| surf.distance(*p).powi(2)).sum();
                if best.as_ref().is_none_or(|(b, _)| rss < *b) {
                    best = Some((rss, s));
                }
            }
            surface_of(model, &best.expect("starts").1)
        }
    }
}

/// Fit quality of `s` on `points` with `k` free parameters (module doc).
pub fn quality(s: &Surface, points: &[Principal], k: usize) -> Quality {
    let n = points.len() as f64;
    let rss: f64 = points.iter().map(|p| s.distance(*p).powi(2)).sum();
    let qm = points.iter().map(|p| p.q()).sum::<f64>() / n;
    // The constant-q model's residual, normalised by ‖∇q‖ = sqrt(3/2).
    let tss: f64 = points
        .iter()
        .map(|p| ((p.q() - qm) / 1.5f64.sqrt()).powi(2))
        .sum();
    let pm = points.iter().map(|p| p.p()).sum::<f64>() / n;
    let rms = (rss / n).sqrt();
    Quality {
        points: points.len(),
        parameters: k,
        rms_pa: rms,
        rms_relative: rms / pm.abs().max(1e-300),
        r_squared: if tss > 0.0 { 1.0 - rss / tss } else { f64::NAN },
        aic: n * (rss / n).max(1e-300).ln() + 2.0 * k as f64,
    }
}

/// Fit `model` with bootstrap intervals from `resamples` resamples (seeded).
pub fn fit(
    model: Model,
    points: &[Principal],
    resamples: usize,
    seed: u64,
) -> Result<Fit, FitError> {
    for (i, p) in points.iter().enumerate() {
        if !(p.s1.is_finite() && p.s2.is_finite() && p.s3.is_finite()) {
            return Err(FitError::NotFinite {
                index: i,
                s1: p.s1,
                s2: p.s2,
                s3: p.s3,
            });
        }
    }
    if points.len() < model.min_points() {
        return Err(FitError::TooFew {
            model: model.name(),
            needed: model.min_points(),
            got: points.len(),
        });
    }
    let surface = fit_point(model, points);
    let best = reported(&surface);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<Vec<f64>> = vec![Vec::with_capacity(resamples); best.len()];
    let mut sample = Vec::with_capacity(points.len());
    for _ in 0..resamples {
        sample.clear();
        for _ in 0..points.len() {
            sample.push(points[rng.random_range(0..points.len())]);
        }
        let s = fit_point(model, &sample);
        for (d, v) in draws.iter_mut().zip(reported(&s)) {
            d.push(v);
        }
    }
    let parameters = names(model)
        .into_iter()
        .zip(best.iter())
        .zip(draws.iter_mut())
        .map(|((name, &value), d)| {
            d.sort_by(f64::total_cmp);
            let q = |f: f64| {
                if d.is_empty() {
                    value
                } else {
                    d[((f * (d.len() - 1) as f64).round() as usize).min(d.len() - 1)]
                }
            };
            Estimate {
                name: name.into(),
                value,
                ci95: [q(0.025), q(0.975)],
            }
        })
        .collect();
    Ok(Fit {
        surface,
        parameters,
        quality: quality(&surface, points, model.parameters()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
                let mut v: [f64; 3] = [0.0; 3].map(|_| rng.random_range(-1e4..1e5));
                v.sort_by(|a, b| b.total_cmp(a));
                let s = Principal {
                    s1: v[0],
                    s2: v[1],
                    s3: v[2],
                };
                let (f, _) = surface.value_and_gradient(s);
                assert_eq!(surface.value(s).to_bits(), f.to_bits(), "{surface:?} {s:?}");
            }
        }
    }
}
