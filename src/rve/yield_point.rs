//! Failure and yield of one test (docs/DESIGN.md stage 2; supplement D).
//!
//! From the samples of a loading path:
//! - **peak**: the state of largest mobilized friction, `sin φ = (s1 − s3) / (s1 + s3)` on the
//!   compression-positive principal stresses;
//! - **critical**: the mean state over the steady window at the end of the test — for a test
//!   run until steady, its steady part (from MSER's start of it, [`super::stationarity`],
//!   but at least the last `test.steady_window` of loading strain, so a test that ended by
//!   its cap is averaged over that); otherwise the longest tail (at least the last 20% of the
//!   samples) whose stress ratio shows no trend larger than its own spread. Reported with
//!   that spread and the window, and with the batch-means statistics of sin φ and of the
//!   solid fraction over it ([`super::stationarity`]: each mean's standard error, which are
//!   the point's standard errors, its trend's and curvature's t statistics). The window is
//!   `steady` when neither is significant at 5% for either series (windows too short for
//!   batch means, under 6 samples: when the trend of sin φ is within its spread). The
//!   critical friction angle is that of the mean principal stresses;
//! - the **peak**'s standard errors are the noise of one sample about the curve there: the
//!   residual standard deviation of a least-squares parabola in the loading strain through
//!   the [`PEAK_NEIGHBOURS`] samples on each side of it (n − 3 degrees of freedom). The peak
//!   is one sample, the largest of a noisy series, so it is also biased up by about that
//!   much; the seed-to-seed spread of a sweep shows both;
//! - **dissipation** (supplement D): the first state where the dissipated share of the
//!   external power, ΔD / ΔW between samples, exceeds a threshold (default 0.5): below it the
//!   work done is mostly stored, above it mostly dissipated.

use serde::Serialize;

use glam::{DMat3, DVec3};

use super::protocol::Sample;
use super::stationarity::{BatchMeans, batch_means, steady_start};
use crate::dem::Measurement;

/// One yield point, compression-positive principal stresses s1 >= s2 >= s3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct YieldPoint {
    pub kind: &'static str,
    pub s1_pa: f64,
    pub s2_pa: f64,
    pub s3_pa: f64,
    pub p_pa: f64,
    pub q_pa: f64,
    pub lode_deg: f64,
    pub solid_fraction: f64,
    pub coordination: f64,
    /// The path's loading strain at this point (protocol module doc).
    pub strain: f64,
    /// The standard errors of sin φ and of the solid fraction (module doc); None for the
    /// dissipation point and where too few samples tell.
    pub sin_phi_standard_error: Option<f64>,
    pub solid_fraction_standard_error: Option<f64>,
}

/// Samples on each side of the peak its noise is measured over (module doc).
pub const PEAK_NEIGHBOURS: usize = 5;

/// The standard error of the friction angle of `s1`, `s3` (degrees) from that of its sin φ:
/// dφ = d(sin φ) / cos φ.
pub fn friction_angle_error_deg(s1: f64, s3: f64, sin_phi_se: f64) -> f64 {
    let sin = (s1 - s3) / (s1 + s3);
    (sin_phi_se / (1.0 - sin * sin).sqrt()).to_degrees()
}

/// Mobilized friction angle, degrees, of compression-positive principal stresses s1 >= s3;
/// NaN where s3 < 0: a state with a tension (interlocking grains, rve::lab::physical) has no
/// friction angle of its own (the stress ratio q/p is its measure, and the fit's cohesion or
/// tension says what carries it).
pub fn friction_angle_deg(s1: f64, s3: f64) -> f64 {
    if s3 < 0.0 {
        return f64::NAN;
    }
    ((s1 - s3) / (s1 + s3)).clamp(-1.0, 1.0).asin().to_degrees()
}

fn point(kind: &'static str, s: &Sample) -> YieldPoint {
    let m = &s.m;
    let i = &m.invariants;
    YieldPoint {
        kind,
        s1_pa: i.principal_pa[0],
        s2_pa: i.principal_pa[1],
        s3_pa: i.principal_pa[2],
        p_pa: i.p_pa,
        q_pa: i.q_pa,
        lode_deg: i.lode_deg,
        solid_fraction: m.solid_fraction,
        coordination: m.coordination,
        strain: s.strain,
        sin_phi_standard_error: None,
        solid_fraction_standard_error: None,
    }
}

/// The residual standard deviation of `f` about a least-squares parabola in the loading
/// strain over the samples within [`PEAK_NEIGHBOURS`] of `i` (module doc); None under six.
fn local_noise(samples: &[Sample], i: usize, f: impl Fn(&Sample) -> f64) -> Option<f64> {
    let lo = i.saturating_sub(PEAK_NEIGHBOURS);
    let hi = (i + PEAK_NEIGHBOURS + 1).min(samples.len());
    let near = &samples[lo..hi];
    if near.len() < 6 {
        return None;
    }
    // Centred and scaled strain keeps the normal equations well conditioned.
    let xm = near.iter().map(|s| s.strain).sum::<f64>() / near.len() as f64;
    let scale = near
        .iter()
        .map(|s| (s.strain - xm).abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    // The normal equations of the parabola c0 + c1 x + c2 x².
    let (mut a, mut b) = (DMat3::ZERO, DVec3::ZERO);
    for s in near {
        let x = (s.strain - xm) / scale;
        let basis = DVec3::new(1.0, x, x * x);
        a += crate::math::outer(basis, basis);
        b += basis * f(s);
    }
    if a.determinant().abs() < 1e-300 {
        return None;
    }
    let c = a.inverse() * b;
    let rss: f64 = near
        .iter()
        .map(|s| {
            let x = (s.strain - xm) / scale;
            (f(s) - c[0] - c[1] * x - c[2] * x * x).powi(2)
        })
        .sum();
    Some((rss / (near.len() - 3) as f64).sqrt())
}

/// The critical state's window and spread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CriticalWindow {
    pub first_sample: usize,
    pub samples: usize,
    /// The loading strains the window spans.
    pub strain_from: f64,
    pub strain_to: f64,
    /// Standard deviation of sin φ over the window.
    pub sin_phi_spread: f64,
    /// Trend of sin φ over the window (slope × window length).
    pub sin_phi_trend: f64,
    /// sin φ's batch means over the window: mean, standard error, trend test.
    pub sin_phi: Option<BatchMeans>,
    /// The solid fraction's.
    pub solid_fraction: Option<BatchMeans>,
    /// No significant trend of either (module doc).
    pub steady: bool,
}

/// The fewest samples a test's yield points are found from.
pub const MIN_SAMPLES: usize = 5;

/// Peak, critical and dissipation yield points of a test (none from fewer than
/// [`MIN_SAMPLES`] samples); the critical window of a test run until steady (`steady_window`
/// given) starts at MSER's start, at most `steady_window` before the end, else it is found
/// (module doc).
pub fn yield_points(
    samples: &[Sample],
    dissipation_threshold: f64,
    steady_window: Option<f64>,
) -> (Vec<YieldPoint>, Option<CriticalWindow>) {
    let mut out = Vec::new();
    if samples.len() < MIN_SAMPLES {
        return (out, None);
    }
    let sin_phi: Vec<f64> = samples.iter().map(Sample::sin_phi).collect();
    let phi: Vec<f64> = samples.iter().map(|s| s.m.solid_fraction).collect();
    let i_peak = (0..samples.len())
        .max_by(|&a, &b| sin_phi[a].total_cmp(&sin_phi[b]))
        .expect("samples");
    let mut peak_point = point("peak", &samples[i_peak]);
    peak_point.sin_phi_standard_error = local_noise(samples, i_peak, Sample::sin_phi);
    peak_point.solid_fraction_standard_error = local_noise(samples, i_peak, |s| s.m.solid_fraction);
    out.push(peak_point);

    // Critical: grow the tail window while the trend stays within the spread.
    let n = samples.len();
    let stats = |ys: &[f64]| {
        let k = ys.len() as f64;
        let mean = ys.iter().sum::<f64>() / k;
        let sd = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / k).sqrt();
        let xm = (k - 1.0) / 2.0;
        let sxy: f64 = ys
            .iter()
            .enumerate()
            .map(|(i, y)| (i as f64 - xm) * (y - mean))
            .sum();
        let sxx: f64 = (0..ys.len()).map(|i| (i as f64 - xm).powi(2)).sum();
        let trend = if sxx > 0.0 { sxy / sxx * k } else { 0.0 };
        (sd, trend)
    };
    let min_len = (n / 5).max(3);
    let mut start = n - min_len;
    if let Some(w) = steady_window {
        let last = samples[n - 1].strain;
        let tail = samples.partition_point(|s| s.strain < last - w);
        let mser = steady_start(&sin_phi, &phi).map_or(0, |m| m.0);
        start = mser.min(tail).min(n - 3);
    } else {
        while start > 0 {
            let (sd, trend) = stats(&sin_phi[start - 1..]);
            if trend.abs() > sd.max(1e-12) {
                break;
            }
            start -= 1;
        }
    }
    let window = &samples[start..];
    let (sd, trend) = stats(&sin_phi[start..]);
    let k = window.len() as f64;
    let mean = |f: &dyn Fn(&Measurement) -> f64| window.iter().map(|s| f(&s.m)).sum::<f64>() / k;
    let mut crit = point("critical", window.last().expect("window"));
    crit.s1_pa = mean(&|m| m.invariants.principal_pa[0]);
    crit.s2_pa = mean(&|m| m.invariants.principal_pa[1]);
    crit.s3_pa = mean(&|m| m.invariants.principal_pa[2]);
    crit.p_pa = mean(&|m| m.invariants.p_pa);
    crit.q_pa = mean(&|m| m.invariants.q_pa);
    crit.lode_deg = mean(&|m| m.invariants.lode_deg);
    crit.solid_fraction = mean(&|m| m.solid_fraction);
    crit.coordination = mean(&|m| m.coordination);
    let sin_phi_stats = batch_means(&sin_phi[start..]);
    let phi_stats = batch_means(&phi[start..]);
    crit.sin_phi_standard_error = sin_phi_stats.map(|b| b.standard_error);
    crit.solid_fraction_standard_error = phi_stats.map(|b| b.standard_error);
    out.push(crit);
    let steady = match (sin_phi_stats, phi_stats) {
        (Some(a), Some(b)) => a.steady && b.steady,
        _ => trend.abs() <= sd.max(1e-12),
    };
    let critical = CriticalWindow {
        first_sample: start,
        samples: window.len(),
        strain_from: window[0].strain,
        strain_to: samples[n - 1].strain,
        sin_phi_spread: sd,
        sin_phi_trend: trend,
        sin_phi: sin_phi_stats,
        solid_fraction: phi_stats,
        steady,
    };

    // Dissipation: first sample interval where ΔD / ΔW exceeds the threshold.
    for w in samples.windows(2) {
        let (a, b) = (&w[0].m.ledger, &w[1].m.ledger);
        let dw = b.work_j - a.work_j;
        let dd = b.dissipated_j() - a.dissipated_j();
        if dw > 0.0 && dd / dw > dissipation_threshold {
            out.push(point("dissipation", &w[1]));
            break;
        }
    }
    (out, Some(critical))
}
