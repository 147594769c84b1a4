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
//!   two-sided 5% point of Student's t with `B − 2` degrees of freedom. A test on the raw
//!   samples would take their correlation for a trend and flag almost every window (the
//!   test below shows both).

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
    pub steady: bool,
    /// The batch means are still correlated at the fewest batches (the window is too short
    /// for its correlation time: the standard error is then too small).
    pub correlated: bool,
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
    let se_slope = (residual / sxx).sqrt();
    let trend_t = if se_slope > 0.0 {
        slope / se_slope
    } else if slope == 0.0 {
        0.0
    } else {
        f64::INFINITY
    };
    let t_critical = T_CRITICAL[batches - 3];
    BatchMeans {
        mean,
        standard_error: (var / k).sqrt(),
        batches,
        trend_t,
        t_critical,
        steady: trend_t.abs() < t_critical,
        correlated,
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

    /// Correlated noise without a trend is steady about as often as the test's level says
    /// (flagged in at most 10% of 400 series, nominal 5%), where a t-test on the raw samples
    /// flags most; a drift of two standard deviations over the window is found in at least
    /// 90% (one is found in about 73%: the power of ten batches); and the standard error is the spread of the means over series to within 25%.
    #[test]
    fn batch_means_find_a_trend_and_not_correlated_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (runs, n, a) = (400, 2000, 0.9);
        let (mut flagged, mut naive_flagged, mut found) = (0, 0, 0);
        let (mut means, mut errors) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            let x = series(&mut rng, n, a, 0.0);
            let b = batch_means(&x).unwrap();
            flagged += usize::from(!b.steady);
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
        println!("flagged {flagged}, naive {naive_flagged}, drift found {found} of {runs}");
        assert!(flagged * 10 <= runs, "noise flagged in {flagged} of {runs}");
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

    /// Too short a series has no statistics; a constant one is steady with no error.
    #[test]
    fn short_and_constant_series() {
        assert!(batch_means(&[1.0; 5]).is_none());
        let b = batch_means(&[2.0; 40]).unwrap();
        assert_eq!((b.mean, b.standard_error, b.steady), (2.0, 0.0, true));
        assert_eq!(b.batches, BATCHES);
    }
}
