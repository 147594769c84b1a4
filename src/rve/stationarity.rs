//! Whether a test's tail is steady, and how sure its mean is: the method of batch means for
//! a series whose samples are correlated (successive states of one packing are).
//!
//! The window's `n` samples are cut into `B` consecutive batches of equal length (the first
//! samples dropped when `n` does not divide). When a batch is much longer than the series'
//! correlation time, the batch means are nearly independent and normal (Law & Kelton,
//! Simulation Modeling and Analysis, §9.5.3; Flyvbjerg & Petersen, J. Chem. Phys. 91, 461,
//! 1989, for the same idea as blocking). So:
//!
//! - the batches must be long enough: starting from [`BATCHES`], the count is lowered (10,
//!   then 5, then 3) while the batch means' lag-1 autocorrelation is above `2/√B`, the 5%
//!   band of uncorrelated means; `correlated` says the three batches left still are. A
//!   window much shorter than the correlation time cannot show it (it looks like a smooth
//!   curve; of 400 windows of 30 samples at a correlation time of 200, 46% passed as steady
//!   here): the window must be long, which is the lab's part (running until steady);
//! - the **standard error** of the window's mean is `sd(batch means) / √B`;
//! - the **trend** is the least-squares slope of the batch means against their index, and the
//!   window is **steady** when that slope is not significant: `|t| = |b| / SE(b)` below the
//!   two-sided 5% point of Student's t with `B − 2` degrees of freedom — nor the curvature,
//!   the quadratic term of a parabola through them, against `B − 3` (a rise and a fall has no
//!   slope, and at ten batches its means about their line are not correlated enough to show
//!   it). A test on the raw samples would take their correlation for a trend and flag
//!   almost every window (the test below shows both).
//!
//! **Where the steady part starts** is found by MSER-5, the marginal standard error rule
//! (White, Simulation 69, 323, 1997; the warm-up method Hoad, Robinson & Davies, J. Oper. Res.
//! Soc. 61, 2010, found the most reliable): over the means `y` of consecutive batches of
//! [`MSER_BATCH`] samples, the start `d` minimising `Σ_{i≥d} (y_i − ȳ_d)² / (n − d)²` — the
//! squared standard error of the mean that is left, whose numerator drops as the transient
//! is cut and whose denominator grows as data are kept. It is searched over all but the
//! last [`MSER_KEPT`] batches; a minimum in the second half says the series is still in its
//! transient (the run is too short).
//!
//! **Running until steady** ([`steady_from`]): a test that runs until its critical state is
//! steady stops at the first sample where, from the later of the two MSER starts (sin φ's
//! and the solid fraction's), the series is in its first half, spans at least the stated
//! window of loading strain (`test.steady_window`), and is settled in both sin φ and the
//! solid fraction ([`settled`]: each steady by batch means at the full ten batches, not
//! correlated). A fixed window at the end alone is not enough with a thousand grains: their
//! stress ratio wanders over about 0.1 of strain, and a short window passes a slope down
//! from the peak as steady, a long one a softening and a recovery.

/// Batches a window is cut into (fewer when it has under two samples a batch).
pub const BATCHES: usize = 10;

/// Two-sided 5% points of Student's t, by degrees of freedom 1 to 8.
const T_CRITICAL: [f64; 8] = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306];

/// A window's batch-means statistics.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BatchMeans {
    pub mean: f64,
    pub standard_error: f64,
    pub batches: usize,
    /// The trend's t statistic (slope of the batch means over its standard error).
    pub trend_t: f64,
    /// The critical |t| it is held against.
    pub t_critical: f64,
    /// The t statistic of the batch means' curvature (a parabola's quadratic term), held
    /// against Student's t with one degree of freedom fewer.
    pub curvature_t: f64,
    pub steady: bool,
    /// The batch means are still correlated at the fewest batches (the window is too short
    /// for its correlation time: the standard error is then too small).
    pub correlated: bool,
}

impl BatchMeans {
    /// Steady at the full [`BATCHES`], not correlated (module doc).
    pub fn settled(&self) -> bool {
        self.steady && !self.correlated && self.batches == BATCHES
    }
}

/// Whether a window of sin φ and solid fraction is settled in both (module doc); false for
/// a window too short for batch means.
pub fn settled(sin_phi: &[f64], solid_fraction: &[f64]) -> bool {
    let ok = |x: &[f64]| batch_means(x).is_some_and(|b| b.settled());
    ok(sin_phi) && ok(solid_fraction)
}

/// Samples a batch of MSER (MSER-5).
pub const MSER_BATCH: usize = 5;

/// Batches MSER keeps at the least.
pub const MSER_KEPT: usize = 10;

/// MSER-5's start of the steady part of `series`, a sample index (module doc), with
/// whether it lies in the first half; None for a series under [`MSER_KEPT`] batches.
pub fn mser_start(series: &[f64]) -> Option<(usize, bool)> {
    let n = series.len() / MSER_BATCH;
    if n < MSER_KEPT {
        return None;
    }
    let y: Vec<f64> = series
        .chunks_exact(MSER_BATCH)
        .map(|c| c.iter().sum::<f64>() / MSER_BATCH as f64)
        .collect();
    // Suffix sums of y and y² give each start's statistic in O(1).
    let (mut s1, mut s2) = (0.0, 0.0);
    let mut best = (f64::INFINITY, 0);
    let mut stats = vec![0.0; n];
    for d in (0..n).rev() {
        s1 += y[d];
        s2 += y[d] * y[d];
        let k = (n - d) as f64;
        stats[d] = ((s2 - s1 * s1 / k).max(0.0)) / (k * k);
    }
    for (d, &v) in stats.iter().enumerate().take(n - MSER_KEPT + 1) {
        if v < best.0 {
            best = (v, d);
        }
    }
    Some((best.1 * MSER_BATCH, best.1 <= n / 2))
}

/// Where the steady part of a test starts, if the test is steady (module doc): sin φ,
/// solid fraction and loading strain per sample, `window` the least strain it spans.
pub fn steady_from(
    sin_phi: &[f64],
    solid_fraction: &[f64],
    strain: &[f64],
    window: f64,
) -> Option<usize> {
    let (from, first_half) = steady_start(sin_phi, solid_fraction)?;
    let long = *strain.last()? - strain[from] >= window;
    (first_half && long && settled(&sin_phi[from..], &solid_fraction[from..])).then_some(from)
}

/// The later of MSER's starts of sin φ and of the solid fraction (module doc), and whether
/// both lie in their series' first half; None for series too short for MSER.
pub fn steady_start(sin_phi: &[f64], solid_fraction: &[f64]) -> Option<(usize, bool)> {
    let (a, first_a) = mser_start(sin_phi)?;
    let (b, first_b) = mser_start(solid_fraction)?;
    Some((a.max(b), first_a && first_b))
}

/// The batch-means statistics of `series`, None with fewer than 6 samples (three batches of
/// two).
pub fn batch_means(series: &[f64]) -> Option<BatchMeans> {
    let most = BATCHES.min(series.len() / 2);
    if most < 3 {
        return None;
    }
    let mut counts: Vec<usize> = [10, 5, 3].into_iter().filter(|b| *b <= most).collect();
    if counts.first() != Some(&most) {
        counts.insert(0, most);
    }
    let last = counts.len() - 1;
    for (i, b) in counts.into_iter().enumerate() {
        let r1 = lag1(&means_of(series, b));
        let correlated = r1 > 2.0 / (b as f64).sqrt();
        if !correlated || i == last {
            return Some(with(series, b, correlated));
        }
    }
    unreachable!("the last count returns")
}

/// The means of `b` consecutive equal batches of `series`' tail.
fn means_of(series: &[f64], b: usize) -> Vec<f64> {
    let len = series.len() / b;
    let tail = &series[series.len() - b * len..];
    tail.chunks(len)
        .map(|c| c.iter().sum::<f64>() / len as f64)
        .collect()
}

/// The least-squares line of a series against its index: mean, slope, `Σ (i − ī)²`, and
/// the residuals about it.
struct Line {
    mean: f64,
    slope: f64,
    sxx: f64,
    residuals: Vec<f64>,
}

impl Line {
    fn of(x: &[f64]) -> Self {
        let k = x.len() as f64;
        let (mean, xm) = (x.iter().sum::<f64>() / k, (k - 1.0) / 2.0);
        let sxx: f64 = (0..x.len()).map(|i| (i as f64 - xm).powi(2)).sum();
        let slope = (x.iter().enumerate())
            .map(|(i, v)| (i as f64 - xm) * (v - mean))
            .sum::<f64>()
            / sxx;
        let residuals = (x.iter().enumerate())
            .map(|(i, v)| v - mean - slope * (i as f64 - xm))
            .collect();
        Self {
            mean,
            slope,
            sxx,
            residuals,
        }
    }
}

/// Lag-1 autocorrelation of `x` about its least-squares line (a trend alone would make
/// the means look correlated, and the count would drop where the trend test needs it).
fn lag1(x: &[f64]) -> f64 {
    let r = Line::of(x).residuals;
    let var: f64 = r.iter().map(|v| v * v).sum();
    if var == 0.0 {
        return 0.0;
    }
    r.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / var
}

/// The statistics at `batches` batches.
fn with(series: &[f64], batches: usize, correlated: bool) -> BatchMeans {
    let means = means_of(series, batches);
    let k = batches as f64;
    let Line {
        mean,
        slope,
        sxx,
        residuals,
    } = Line::of(&means);
    let var = means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (k - 1.0);
    let residual = residuals.iter().map(|r| r * r).sum::<f64>() / (k - 2.0);
    let trend_t = t_statistic(slope, (residual / sxx).sqrt());
    let t_critical = T_CRITICAL[batches - 3];
    let curvature_t = curvature_t(&residuals);
    let curvature_ok = batches < 4 || curvature_t.abs() < T_CRITICAL[batches - 4];
    BatchMeans {
        mean,
        standard_error: (var / k).sqrt(),
        batches,
        trend_t,
        t_critical,
        curvature_t,
        steady: trend_t.abs() < t_critical && curvature_ok,
        correlated,
    }
}

/// The t statistic of the quadratic term of a least-squares parabola through a series of
/// batch means, from their `residuals` about their line ([`Line`]): the quadratic
/// `q_i = x_i² − mean(x²)` of the centred index is orthogonal to 1 and x, so its coefficient
/// is that of the residuals (`k − 3` degrees of freedom); 0 under four.
fn curvature_t(residuals: &[f64]) -> f64 {
    let k = residuals.len();
    if k < 4 {
        return 0.0;
    }
    let xm = (k as f64 - 1.0) / 2.0;
    let x2m = (0..k).map(|i| (i as f64 - xm).powi(2)).sum::<f64>() / k as f64;
    let q: Vec<f64> = (0..k).map(|i| (i as f64 - xm).powi(2) - x2m).collect();
    let sqq = q.iter().map(|v| v * v).sum::<f64>();
    let c2 = q.iter().zip(residuals).map(|(a, r)| a * r).sum::<f64>() / sqq;
    let rss: f64 = q
        .iter()
        .zip(residuals)
        .map(|(a, r)| (r - c2 * a).powi(2))
        .sum();
    t_statistic(c2, (rss / (k as f64 - 3.0) / sqq).sqrt())
}

/// `value / se`, 0 for a zero value with no error and infinite for a non-zero one.
fn t_statistic(value: f64, se: f64) -> f64 {
    if se > 0.0 {
        value / se
    } else if value == 0.0 {
        0.0
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// AR(1) noise `x_i = a x_{i−1} + e_i` of unit variance, correlation time about
    /// (1 + a)/(1 − a) samples, plus a linear drift of `drift` over the series.
    fn series(rng: &mut ChaCha8Rng, n: usize, a: f64, drift: f64) -> Vec<f64> {
        let s = (1.0 - a * a).sqrt();
        let mut x = 0.0;
        (0..n)
            .map(|i| {
                // A sum of uniforms: near normal, unit variance.
                let e: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
                x = a * x + s * e;
                x + drift * i as f64 / n as f64
            })
            .collect()
    }

    /// Correlated noise without a trend is flagged about as often as each test's level says
    /// (its slope and its curvature each in at most 10% of 400 series, nominal 5%), where a
    /// t-test on the raw samples flags most; a drift of two standard deviations over the
    /// window is found in at least 90% (one is found in about 73%: the power of ten batches);
    /// and the standard error is the spread of the means over series to within 25%.
    #[test]
    fn batch_means_find_a_trend_and_not_correlated_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (runs, n, a) = (400, 2000, 0.9);
        let (mut flagged, mut naive_flagged, mut found) = (0, 0, 0);
        let mut curved = 0;
        let (mut means, mut errors) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            let x = series(&mut rng, n, a, 0.0);
            let b = batch_means(&x).unwrap();
            flagged += usize::from(b.trend_t.abs() >= b.t_critical);
            curved += usize::from(b.curvature_t.abs() >= T_CRITICAL[b.batches - 4]);
            means.push(b.mean);
            errors.push(b.standard_error);
            // The raw samples as if independent: n batches of one (t critical about 1.96).
            let k = n as f64;
            let xm = (k - 1.0) / 2.0;
            let mean = x.iter().sum::<f64>() / k;
            let sxx: f64 = (0..n).map(|i| (i as f64 - xm).powi(2)).sum();
            let slope = (x.iter().enumerate())
                .map(|(i, v)| (i as f64 - xm) * (v - mean))
                .sum::<f64>()
                / sxx;
            let res = (x.iter().enumerate())
                .map(|(i, v)| (v - mean - slope * (i as f64 - xm)).powi(2))
                .sum::<f64>()
                / (k - 2.0);
            naive_flagged += usize::from((slope / (res / sxx).sqrt()).abs() > 1.96);
            let drifting = series(&mut rng, n, a, 2.0);
            found += usize::from(!batch_means(&drifting).unwrap().steady);
        }
        println!(
            "slope flagged {flagged}, curvature {curved}, naive {naive_flagged}, drift found \
             {found} of {runs}"
        );
        assert!(
            flagged * 10 <= runs,
            "noise's slope flagged in {flagged} of {runs}"
        );
        assert!(
            curved * 10 <= runs,
            "noise's curvature flagged in {curved} of {runs}"
        );
        assert!(
            naive_flagged * 2 > runs,
            "the naive test flagged only {naive_flagged}"
        );
        assert!(found * 10 >= 9 * runs, "drift found in {found} of {runs}");
        let m = means.iter().sum::<f64>() / runs as f64;
        let spread = (means.iter().map(|x| (x - m).powi(2)).sum::<f64>() / runs as f64).sqrt();
        let se = errors.iter().sum::<f64>() / runs as f64;
        println!("spread of the means {spread:.4}, mean standard error {se:.4}");
        assert!((se / spread - 1.0).abs() < 0.25, "{se} against {spread}");
    }

    /// A decaying transient into correlated noise (a peak softening to the critical state):
    /// MSER-5 starts the steady part near the transient's end, and the rule finds most such
    /// series steady once the part is long enough; a series still drifting at the end (one standard
    /// deviation of its noise every tenth of it) is never steady, and a rise and fall (a
    /// hump) over the whole window is not either.
    #[test]
    fn mser_cuts_the_transient_and_the_rule_waits_for_a_steady_part() {
        let (n, a) = (2400, 0.6);
        let strain: Vec<f64> = (0..n).map(|i| i as f64 / 1000.0).collect();
        let (mut found, mut starts) = (0, Vec::new());
        let mut drifting_steady = 0;
        let mut hump_steady = 0;
        let runs = 100usize;
        for run in 0..runs {
            let mut rng = ChaCha8Rng::seed_from_u64(100 + run as u64);
            let noise = series(&mut rng, n, a, 0.0);
            // The transient: 20 noise levels decaying over 100 samples.
            let x: Vec<f64> = (noise.iter().enumerate())
                .map(|(i, e)| 20.0 * (-(i as f64) / 100.0).exp() + e)
                .collect();
            let phi = series(&mut rng, n, a, 0.0);
            let (start, first_half) = mser_start(&x).unwrap();
            assert!(first_half);
            starts.push(start);
            if steady_from(&x, &phi, &strain, 0.3).is_some() {
                found += 1;
            }
            // Too short yet: the transient is a third of the series.
            assert!(steady_from(&x[..300], &phi[..300], &strain[..300], 0.1).is_none());
            let drifting: Vec<f64> = (noise.iter().enumerate())
                .map(|(i, e)| e + 10.0 * i as f64 / n as f64)
                .collect();
            drifting_steady += usize::from(steady_from(&drifting, &phi, &strain, 0.3).is_some());
            let hump: Vec<f64> = (noise.iter().enumerate())
                .map(|(i, e)| e + 4.0 * (std::f64::consts::PI * i as f64 / n as f64).sin())
                .collect();
            hump_steady += usize::from(steady_from(&hump, &phi, &strain, 0.3).is_some());
        }
        starts.sort();
        let median = starts[starts.len() / 2];
        println!(
            "steady {found} of {runs}, MSER start median {median} (range {}..{}), drifting \
             steady {drifting_steady}, hump steady {hump_steady}",
            starts[0],
            starts[starts.len() - 1]
        );
        // The transient is below the noise after ln(20) 100 = 300 samples. What is left of
        // it in the window and four tests at 5% (slope and curvature of two series) keep a
        // part of the series from passing at this length; a longer run passes more.
        assert!((200..=450).contains(&median), "median start {median}");
        assert!(found * 10 >= 6 * runs, "steady in {found} of {runs}");
        assert!(
            drifting_steady * 20 <= runs,
            "drift passed in {drifting_steady}"
        );
        assert!(hump_steady * 10 <= runs, "hump passed in {hump_steady}");
    }

    /// Too short a series has no statistics; a constant one is steady with no error.
    #[test]
    fn short_and_constant_series() {
        assert!(batch_means(&[1.0; 5]).is_none());
        let b = batch_means(&[2.0; 40]).unwrap();
        assert_eq!((b.mean, b.standard_error, b.steady), (2.0, 0.0, true));
        assert_eq!(b.batches, BATCHES);
    }
}
