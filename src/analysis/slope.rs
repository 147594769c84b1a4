//! The slope-angle fit of supplement G.1 (eq. 38): a line `z = a x + b` through the free
//! surface, found by minimising `Σ D(z_i − (a x_i + b))` with the asymmetric loss
//! `D(r) = ½ r²` for r ≤ 0 and `exp(w r) − (1 + w r)` for r > 0 (w = 100 per metre), so
//! points above the line cost far more than points below: the line rests on the surface
//! points from above. The supplement prints the residual with the opposite sign
//! (`a x_i − z_i + b`), which would keep the line *under* the points; its text ("close to the
//! points but from above") is what is implemented. The points are the surface: the highest
//! particle in each column bin of width `bin_m`.

/// The highest point in each bin of `bin_m` along x: (x, z) pairs.
pub fn surface_points(points: &[(f64, f64)], bin_m: f64) -> Vec<(f64, f64)> {
    let mut bins: std::collections::BTreeMap<i64, (f64, f64)> = Default::default();
    for &(x, z) in points {
        let k = (x / bin_m).floor() as i64;
        let e = bins.entry(k).or_insert((x, z));
        if z > e.1 {
            *e = (x, z);
        }
    }
    bins.into_values().collect()
}

/// Fit the line (module doc) by Newton's method on the convex objective; returns (a, b).
pub fn fit_line(points: &[(f64, f64)], w_per_m: f64) -> Option<(f64, f64)> {
    if points.len() < 2 {
        return None;
    }
    // Start from least squares, raised above every point.
    let n = points.len() as f64;
    let xm = points.iter().map(|p| p.0).sum::<f64>() / n;
    let zm = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - xm).powi(2)).sum();
    let sxz: f64 = points.iter().map(|p| (p.0 - xm) * (p.1 - zm)).sum();
    let mut a = if sxx > 0.0 { sxz / sxx } else { 0.0 };
    let mut b = points
        .iter()
        .map(|p| p.1 - a * p.0)
        .fold(f64::NEG_INFINITY, f64::max);
    let w = w_per_m;
    for _ in 0..100 {
        // Gradient and Hessian in (a, b); r = z − a x − b, dr/da = −x, dr/db = −1.
        let (mut ga, mut gb, mut haa, mut hab, mut hbb) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, z) in points {
            let r = z - a * x - b;
            let (d1, d2) = if r <= 0.0 {
                (r, 1.0)
            } else {
                let e = (w * r).min(50.0).exp();
                (w * (e - 1.0), w * w * e)
            };
            ga -= d1 * x;
            gb -= d1;
            haa += d2 * x * x;
            hab += d2 * x;
            hbb += d2;
        }
        let det = haa * hbb - hab * hab;
        if det.abs() < 1e-300 {
            break;
        }
        let da = -(hbb * ga - hab * gb) / det;
        let db = -(haa * gb - hab * ga) / det;
        a += da;
        b += db;
        if da.abs() < 1e-12 && db.abs() < 1e-12 {
            break;
        }
    }
    Some((a, b))
}

/// The angle of the fitted line, degrees.
pub fn slope_angle_deg(points: &[(f64, f64)], bin_m: f64) -> Option<f64> {
    let s = surface_points(points, bin_m);
    fit_line(&s, 100.0).map(|(a, _)| a.atan().to_degrees())
}
