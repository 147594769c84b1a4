//! Yield surfaces fitted to yield points (docs/DESIGN.md stage 3; the paper's supplement E). The
//! surfaces themselves, their functions and gradients, are [`crate::material::surface`]'s.
//!
//! Fits minimise the Huber loss of the normalised residual `f / ‖∇f‖` (Pa, the distance to
//! the surface for a planar face) by Levenberg–Marquardt, the Huber scale 1.345 times the
//! residuals' median absolute deviation. Confidence intervals (95%) are percentiles of a
//! bootstrap over the yield points (one point per test, so resampling points resamples
//! tests). Fit quality uses the same residual for every model: RMS (Pa and relative to the
//! mean p), R² against the constant-q model, and AIC = n ln(RSS/n) + 2k.
//!
//! **Points weighted by their uncertainty** ([`fit_uncertain`]). A yield point measured with
//! a standard error `se` of its sin φ = (s1 − s3)/(s1 + s3) is uncertain by
//! `σ = se (s1 + s3)/2` Pa in its shear stress `(s1 − s3)/2` at its mean stress, along the
//! residual's direction for the Mohr–Coulomb family. Each residual is divided by its point's
//! σ, relative to the median σ (so the loss keeps its unit): a point known twice as well
//! counts four times in the squares. σ is floored at a quarter of the median (no point
//! outweighs a median one more than 16 times: a standard error is itself an estimate from
//! ten batches), and a point without one takes the median. The bootstrap carries the errors
//! into the intervals: each resampled point's deviator is also scaled by `1 + z se / sin φ`
//! at its p, z standard normal, so an interval holds both the scatter between tests and the
//! uncertainty of each. The quality figures (RMS, R², AIC) and the nested test stay
//! unweighted: they compare models on the same residuals.
//!
//! **Cohesion only where the data show it.** The cohesion of Mohr–Coulomb (and Drucker–Prager)
//! and the tension of F are held at or above zero (below, they are not yield surfaces), and
//! each model is fitted twice: with that intercept free and with it at zero. The card takes
//! the one with the intercept at zero unless a likelihood-ratio test rejects it at 5%:
//! `n ln(RSS₀ / RSS₁) > 2.7055` ([`NESTED_CRITICAL`]; the parameter sits on the edge of its
//! range, so the reference law is ½χ²₀ + ½χ²₁, Self & Liang 1987). Spheres have no cohesion;
//! a fit that invents one from noise at 50–200 kPa would hold up a column living below
//! 10 kPa.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::material::{Estimate, Principal, Quality, Surface};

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
    #[error(
        "yield point {index} has mean pressure {p_pa:e} Pa, not a compression: yield points are \
         compression-positive principal stresses (s1 s2 s3 = {s1:e} {s2:e} {s3:e})"
    )]
    WrongSign {
        index: usize,
        p_pa: f64,
        s1: f64,
        s2: f64,
        s3: f64,
    },
    #[error(
        "the yield points span one pressure ({p_min_pa:e} to {p_max_pa:e} Pa, within \
         {MIN_PRESSURE_SPAN} of each other): a surface's friction and cohesion cannot be told \
         apart from them; test at two confining pressures or more"
    )]
    OnePressure { p_min_pa: f64, p_max_pa: f64 },
}

/// The fewest bootstrap resamples a card's 95% intervals are drawn from (`sandhom fit
/// --resamples`; [`fit`] itself takes 0 for the estimates alone).
pub const MIN_RESAMPLES: usize = 20;

/// The smallest relative span of the points' pressures, (p_max − p_min) / p_max, a fit takes.
pub const MIN_PRESSURE_SPAN: f64 = 0.01;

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

/// The full parameter vector of a fit whose intercept (cohesion or tension, the second
/// parameter) is held at zero when `zero`: the optimiser's vector has it left out.
fn full(x: &[f64], zero: bool) -> Vec<f64> {
    let mut v = x.to_vec();
    if zero {
        v.insert(1, 0.0);
    }
    v
}

/// The optimiser's vector of a full parameter vector (the inverse of [`full`]).
fn reduced<T>(mut v: Vec<T>, zero: bool) -> Vec<T> {
    if zero {
        v.remove(1);
    }
    v
}

/// Parameters of a model as a vector, for the optimiser (the intercept left out when `zero`).
fn surface_of(model: Model, x: &[f64], zero: bool) -> Surface {
    let x = &full(x, zero)[..];
    match model {
        Model::MohrCoulomb | Model::DruckerPrager => {
            // A negative cohesion is not a yield surface: held at or above zero.
            let mc = Surface::MohrCoulomb {
                friction_angle_deg: x[0].clamp(0.0, 89.9),
                cohesion_pa: x[1].max(0.0),
            };
            if model == Model::MohrCoulomb {
                mc
            } else {
                Surface::matched_drucker_prager(x[0].clamp(0.0, 89.9), x[1].max(0.0))
            }
        }
        Model::NonlinearMc => Surface::NonlinearMc {
            a: x[0].abs().max(1e-300),
            tension_pa: x[1].max(0.0),
            exponent: x[2].clamp(0.5, 1.0),
        },
    }
}

fn names(model: Model, zero: bool) -> Vec<&'static str> {
    let all = match model {
        Model::MohrCoulomb => vec!["friction_angle_deg", "cohesion_pa"],
        Model::DruckerPrager => vec!["slope", "cohesion_pa"],
        Model::NonlinearMc => vec!["a", "tension_pa", "exponent"],
    };
    reduced(all, zero)
}

/// The reported parameters of a surface (the intercept left out when `zero`).
fn reported(s: &Surface, zero: bool) -> Vec<f64> {
    reduced(reported_all(s), zero)
}

fn reported_all(s: &Surface) -> Vec<f64> {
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
/// `scale`: each point's residual factor (module doc; empty: all 1).
fn minimise(
    model: Model,
    points: &[Principal],
    scale: &[f64],
    x0: Vec<f64>,
    zero: bool,
) -> Vec<f64> {
    let residuals = |x: &[f64]| -> Vec<f64> {
        let s = surface_of(model, x, zero);
        (points.iter().enumerate())
            .map(|(i, p)| s.distance(*p) * scale.get(i).copied().unwrap_or(1.0))
            .collect()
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
            let trial = reduced(params_of_clamped(model, &full(&trial, zero)), zero);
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
        Model::MohrCoulomb | Model::DruckerPrager => vec![x[0].clamp(0.0, 89.9), x[1].max(0.0)],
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

/// Fit without intervals: the best surface of `model` (its intercept held at zero when
/// `zero`).
pub fn fit_point(model: Model, points: &[Principal], zero: bool) -> Surface {
    fit_point_scaled(model, points, &[], zero)
}

/// [`fit_point`] with each residual multiplied by `scale` (module doc; empty: unweighted).
fn fit_point_scaled(model: Model, points: &[Principal], scale: &[f64], zero: bool) -> Surface {
    let start = mc_linear(points);
    let mc = full(
        &minimise(
            Model::MohrCoulomb,
            points,
            scale,
            reduced(start, zero),
            zero,
        ),
        zero,
    );
    match model {
        Model::MohrCoulomb | Model::DruckerPrager => surface_of(model, &mc, false),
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
                let s = reduced(s, zero);
                let s = match minimise(Model::NonlinearMc, points, scale, s.clone(), zero) {
                    x if x.iter().all(|v| v.is_finite()) => x,
                    _ => s,
                };
                let surf = surface_of(model, &s, zero);
                let rss: f64 = (points.iter().enumerate())
                    .map(|(i, p)| {
                        (surf.distance(*p) * scale.get(i).copied().unwrap_or(1.0)).powi(2)
                    })
                    .sum();
                if best.as_ref().is_none_or(|(b, _)| rss < *b) {
                    best = Some((rss, s));
                }
            }
            surface_of(model, &best.expect("starts").1, zero)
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

/// The smallest and largest mean pressure p of `points`, Pa (the card's
/// `fit.pressure_range_pa`).
pub fn pressure_range(points: &[Principal]) -> [f64; 2] {
    points
        .iter()
        .map(|p| p.p())
        .fold([f64::INFINITY, 0.0], |[lo, hi], p| [lo.min(p), hi.max(p)])
}

/// Fit `model` with bootstrap intervals from `resamples` resamples (seeded).
pub fn fit(
    model: Model,
    points: &[Principal],
    resamples: usize,
    seed: u64,
) -> Result<Fit, FitError> {
    fit_with(model, points, resamples, seed, false)
}

/// [`fit`], the intercept (cohesion, tension) held at zero when `zero`.
pub fn fit_with(
    model: Model,
    points: &[Principal],
    resamples: usize,
    seed: u64,
    zero: bool,
) -> Result<Fit, FitError> {
    fit_uncertain(model, points, &[], resamples, seed, zero)
}

/// Each point's residual factor from the standard errors of its sin φ (module doc): the
/// median σ over the point's σ, σ floored at a quarter of the median; all 1 when no point
/// has one.
pub fn residual_scale(points: &[Principal], sin_phi_se: &[Option<f64>]) -> Vec<f64> {
    let sigma: Vec<Option<f64>> = (points.iter().enumerate())
        .map(|(i, p)| {
            let se = sin_phi_se.get(i).copied().flatten()?;
            let s = se * (p.s1 + p.s3) / 2.0;
            (s.is_finite() && s > 0.0).then_some(s)
        })
        .collect();
    let mut known: Vec<f64> = sigma.iter().flatten().copied().collect();
    if known.is_empty() {
        return vec![1.0; points.len()];
    }
    known.sort_by(f64::total_cmp);
    let median = known[known.len() / 2];
    sigma
        .iter()
        .map(|s| median / s.unwrap_or(median).max(median / 4.0))
        .collect()
}

/// [`fit_with`] with each point weighted by the standard error of its sin φ (`sin_phi_se`,
/// one per point or empty), which the bootstrap also draws from (module doc).
pub fn fit_uncertain(
    model: Model,
    points: &[Principal],
    sin_phi_se: &[Option<f64>],
    resamples: usize,
    seed: u64,
    zero: bool,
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
    for (i, p) in points.iter().enumerate() {
        let p_pa = p.p();
        if p_pa <= 0.0 {
            return Err(FitError::WrongSign {
                index: i,
                p_pa,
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
    let [p_min_pa, p_max_pa] = pressure_range(points);
    if p_max_pa - p_min_pa < MIN_PRESSURE_SPAN * p_max_pa {
        return Err(FitError::OnePressure { p_min_pa, p_max_pa });
    }

    let scale = residual_scale(points, sin_phi_se);
    let surface = fit_point_scaled(model, points, &scale, zero);
    let best = reported(&surface, zero);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draws: Vec<Vec<f64>> = vec![Vec::with_capacity(resamples); best.len()];
    let mut sample = Vec::with_capacity(points.len());
    let mut sample_scale = Vec::with_capacity(points.len());
    for _ in 0..resamples {
        sample.clear();
        sample_scale.clear();
        for _ in 0..points.len() {
            let i = rng.random_range(0..points.len());
            let mut p = points[i];
            if let Some(se) = sin_phi_se.get(i).copied().flatten()
                && se.is_finite()
                && se > 0.0
            {
                let sin = (p.s1 - p.s3) / (p.s1 + p.s3);
                // Box–Muller: a standard normal from two uniforms.
                let (u, v): (f64, f64) = (rng.random(), rng.random());
                let z = (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos();
                let f = (1.0 + z * se / sin.max(1e-12)).max(0.0);
                let m = p.p();
                p = Principal::sorted([m + (p.s1 - m) * f, m + (p.s2 - m) * f, m + (p.s3 - m) * f]);
            }
            sample.push(p);
            sample_scale.push(scale[i]);
        }
        let s = fit_point_scaled(model, &sample, &sample_scale, zero);
        for (d, v) in draws.iter_mut().zip(reported(&s, zero)) {
            d.push(v);
        }
    }
    let parameters = names(model, zero)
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
        quality: quality(&surface, points, model.parameters() - usize::from(zero)),
    })
}

/// The 5% critical value of the likelihood ratio for a parameter tested at the edge of its
/// range (cohesion or tension = 0, which may not go below): the mixture ½χ²₀ + ½χ²₁ of Self
/// & Liang (1987), whose upper 5% point is χ²₁'s upper 10%.
pub const NESTED_CRITICAL: f64 = 2.7055;

/// A comparison of a model with its intercept free against the same model with it held at
/// zero (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Nested {
    /// The free intercept's value, Pa.
    pub free_value_pa: f64,
    /// The likelihood ratio `n ln(RSS₀ / RSS₁)` of the residuals (Gaussian), ≥ 0.
    pub statistic: f64,
    pub critical: f64,
    /// Whether the data reject the zero intercept (the free model is kept).
    pub free_kept: bool,
}

/// Compare `free` with `zero` (the same model fitted with its intercept at zero, on the same
/// `n` points): keep the simpler unless the likelihood ratio passes [`NESTED_CRITICAL`].
pub fn nested(free: &Fit, zero: &Fit) -> Nested {
    let n = free.quality.points as f64;
    let rss = |f: &Fit| n * f.quality.rms_pa.powi(2);
    let statistic = (n * (rss(zero).max(1e-300) / rss(free).max(1e-300)).ln()).max(0.0);
    let free_value_pa = reported_all(&free.surface)[1];
    Nested {
        free_value_pa,
        statistic,
        critical: NESTED_CRITICAL,
        free_kept: free_value_pa > 0.0 && statistic > NESTED_CRITICAL,
    }
}
