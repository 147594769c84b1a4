//! Elasticity curves from elastic.csv (docs/DESIGN.md stage 3; supplement F's B(V) and μ_L(D)).
//!
//! - **Bulk modulus** B against the volumetric Hencky strain ε_v from the stress-free state
//!   (compression positive; the isotropic unloading branches, `kind = bulk`).
//! - **Shear modulus** μ_L against the deviatoric strain norm ‖e‖ (the shear probes,
//!   `kind = shear_tangent`; `shear_secant` rows are kept for plots only).
//!
//! Each becomes a **monotone piecewise-linear table**: the rows sorted by strain, grouped into
//! at most `bins` bins of equal count (mean strain, mean modulus), then made monotone by the
//! pool-adjacent-violators algorithm — non-decreasing for B (a packing stiffens as it is
//! compressed), non-increasing for μ_L (it softens as it is sheared). Between knots the
//! modulus is interpolated linearly; **outside the measured range it is held at the end
//! values** (no extrapolation of a trend the data do not show). Alongside, a **power law in
//! pressure** `M = M_ref (p / p_ref)^n` (least squares in log–log; n = 1/3 for Hertz
//! contacts, 0 for linear springs at fixed coordination) is fitted for reference, with
//! p_ref the geometric mean pressure of the rows.

use crate::material::{Curve, PowerLaw};

/// Pool adjacent violators: the closest non-decreasing sequence (weighted least squares).
fn isotonic_increasing(y: &[f64], w: &[f64]) -> Vec<f64> {
    let mut blocks: Vec<(f64, f64, usize)> = Vec::new(); // (mean, weight, count)
    for (v, wt) in y.iter().zip(w) {
        blocks.push((*v, *wt, 1));
        while blocks.len() > 1 {
            let n = blocks.len();
            if blocks[n - 2].0 <= blocks[n - 1].0 {
                break;
            }
            let b = blocks.pop().expect("two blocks");
            let a = blocks.last_mut().expect("two blocks");
            let wsum = a.1 + b.1;
            a.0 = (a.0 * a.1 + b.0 * b.1) / wsum;
            a.1 = wsum;
            a.2 += b.2;
        }
    }
    blocks
        .into_iter()
        .flat_map(|(m, _, c)| std::iter::repeat_n(m, c))
        .collect()
}

/// A monotone table from (strain, modulus) rows (module doc); `increasing` picks the direction.
pub fn monotone_table(rows: &[(f64, f64)], bins: usize, increasing: bool) -> Curve {
    let mut r: Vec<(f64, f64)> = rows
        .iter()
        .copied()
        .filter(|(e, m)| e.is_finite() && m.is_finite())
        .collect();
    r.sort_by(|a, b| a.0.total_cmp(&b.0));
    if r.is_empty() {
        return Curve {
            strain: vec![],
            modulus_pa: vec![],
        };
    }
    let bins = bins.clamp(1, r.len());
    let mut xs = Vec::with_capacity(bins);
    let mut ys = Vec::with_capacity(bins);
    let mut ws = Vec::with_capacity(bins);
    for b in 0..bins {
        let (lo, hi) = (b * r.len() / bins, (b + 1) * r.len() / bins);
        let chunk = &r[lo..hi];
        let k = chunk.len() as f64;
        xs.push(chunk.iter().map(|c| c.0).sum::<f64>() / k);
        ys.push(chunk.iter().map(|c| c.1).sum::<f64>() / k);
        ws.push(k);
    }
    let ys = if increasing {
        isotonic_increasing(&ys, &ws)
    } else {
        let neg: Vec<f64> = ys.iter().map(|v| -v).collect();
        isotonic_increasing(&neg, &ws)
            .into_iter()
            .map(|v| -v)
            .collect()
    };
    // Equal strains (several bins at one strain) would make interpolation ill-defined: merge.
    let mut strain: Vec<f64> = Vec::new();
    let mut modulus: Vec<f64> = Vec::new();
    for (x, y) in xs.into_iter().zip(ys) {
        if strain.last().is_some_and(|l| x <= *l) {
            *modulus.last_mut().expect("paired") = y;
        } else {
            strain.push(x);
            modulus.push(y);
        }
    }
    Curve {
        strain,
        modulus_pa: modulus,
    }
}

/// Least-squares power law of modulus against pressure, rows (p, modulus).
pub fn power_law(rows: &[(f64, f64)]) -> Option<PowerLaw> {
    let r: Vec<(f64, f64)> = rows
        .iter()
        .copied()
        .filter(|(p, m)| *p > 0.0 && *m > 0.0 && p.is_finite() && m.is_finite())
        .map(|(p, m)| (p.ln(), m.ln()))
        .collect();
    if r.is_empty() {
        return None;
    }
    let n = r.len() as f64;
    let xm = r.iter().map(|v| v.0).sum::<f64>() / n;
    let ym = r.iter().map(|v| v.1).sum::<f64>() / n;
    let sxx: f64 = r.iter().map(|v| (v.0 - xm).powi(2)).sum();
    let sxy: f64 = r.iter().map(|v| (v.0 - xm) * (v.1 - ym)).sum();
    let syy: f64 = r.iter().map(|v| (v.1 - ym).powi(2)).sum();
    let spread = sxx / n;
    // One pressure (within 1%): no exponent can be told.
    let (slope, r2) = if spread > 1e-4 {
        let b = sxy / sxx;
        let res: f64 = r.iter().map(|v| (v.1 - ym - b * (v.0 - xm)).powi(2)).sum();
        (b, Some(if syy > 0.0 { 1.0 - res / syy } else { 1.0 }))
    } else {
        (0.0, None)
    };
    Some(PowerLaw {
        modulus_ref_pa: ym.exp(),
        p_ref_pa: xm.exp(),
        exponent: slope,
        r_squared: r2,
    })
}
