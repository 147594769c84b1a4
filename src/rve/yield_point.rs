//! Failure and yield of one test (docs/DESIGN.md stage 2; supplement D).
//!
//! From the samples of a loading path:
//! - **peak**: the state of largest mobilized friction, `sin φ = (s1 − s3) / (s1 + s3)` on the
//!   compression-positive principal stresses;
//! - **critical**: the mean state over the steady window at the end of the test — the longest
//!   tail (at least the last 20% of the samples) whose stress ratio shows no trend larger than
//!   its own spread; reported with that spread and the window, and with the batch-means
//!   statistics of sin φ and of the solid fraction over it ([`super::stationarity`]: each
//!   mean's standard error, its trend's t statistic). The window is `steady` when neither
//!   trend is significant at 5% (windows too short for batch means, under 6 samples: when the
//!   trend of sin φ is within its spread);
//! - **dissipation** (supplement D): the first state where the dissipated share of the
//!   external power, ΔD / ΔW between samples, exceeds a threshold (default 0.5): below it the
//!   work done is mostly stored, above it mostly dissipated.

use serde::Serialize;

use super::protocol::Sample;
use super::stationarity::{BatchMeans, batch_means};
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
}

/// Mobilized friction angle, degrees.
pub fn friction_angle_deg(s1: f64, s3: f64) -> f64 {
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
    }
}

fn sin_phi(m: &Sample) -> f64 {
    let s = m.m.invariants.principal_pa;
    (s[0] - s[2]) / (s[0] + s[2])
}

/// The critical state's window and spread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CriticalWindow {
    pub first_sample: usize,
    pub samples: usize,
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
/// [`MIN_SAMPLES`] samples).
pub fn yield_points(
    samples: &[Sample],
    dissipation_threshold: f64,
) -> (Vec<YieldPoint>, Option<CriticalWindow>) {
    let mut out = Vec::new();
    if samples.len() < MIN_SAMPLES {
        return (out, None);
    }
    let peak = samples
        .iter()
        .max_by(|a, b| sin_phi(a).total_cmp(&sin_phi(b)))
        .expect("samples");
    out.push(point("peak", peak));

    // Critical: grow the tail window while the trend stays within the spread.
    let n = samples.len();
    let stats = |w: &[Sample]| {
        let k = w.len() as f64;
        let ys: Vec<f64> = w.iter().map(sin_phi).collect();
        let mean = ys.iter().sum::<f64>() / k;
        let sd = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / k).sqrt();
        let xm = (k - 1.0) / 2.0;
        let sxy: f64 = ys
            .iter()
            .enumerate()
            .map(|(i, y)| (i as f64 - xm) * (y - mean))
            .sum();
        let sxx: f64 = (0..w.len()).map(|i| (i as f64 - xm).powi(2)).sum();
        let trend = if sxx > 0.0 { sxy / sxx * k } else { 0.0 };
        (sd, trend)
    };
    let min_len = (n / 5).max(3);
    let mut start = n - min_len;
    while start > 0 {
        let (sd, trend) = stats(&samples[start - 1..]);
        if trend.abs() > sd.max(1e-12) {
            break;
        }
        start -= 1;
    }
    let window = &samples[start..];
    let (sd, trend) = stats(window);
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
    out.push(crit);
    let sin_phi_stats = batch_means(&window.iter().map(sin_phi).collect::<Vec<_>>());
    let phi_stats = batch_means(
        &window
            .iter()
            .map(|s| s.m.solid_fraction)
            .collect::<Vec<_>>(),
    );
    let steady = match (sin_phi_stats, phi_stats) {
        (Some(a), Some(b)) => a.steady && b.steady,
        _ => trend.abs() <= sd.max(1e-12),
    };
    let critical = CriticalWindow {
        first_sample: start,
        samples: window.len(),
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
