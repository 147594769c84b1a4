//! The card's elasticity curves (supplement F's B(V) and μ_L(D)): a tangent modulus against
//! a strain, as a monotone piecewise-linear table, and a power law in pressure kept for
//! reference. `fit::elasticity` makes them from elastic.csv; the MPM's Hencky law reads them.
//!
//! - **Bulk modulus** B against the volumetric Hencky strain ε_v from the stress-free state
//!   (compression positive).
//! - **Shear modulus** μ_L against the deviatoric Hencky strain norm ‖e‖.
//!
//! Between knots the modulus is interpolated linearly; **outside the measured range it is
//! held at the end values** (no extrapolation of a trend the data do not show). The power law
//! is `M = M_ref (p / p_ref)^n`.

use serde::{Deserialize, Serialize};

/// A monotone piecewise-linear curve modulus(strain).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    pub strain: Vec<f64>,
    pub modulus_pa: Vec<f64>,
}

impl Curve {
    /// The modulus at `strain`, held constant outside the knots.
    pub fn at(&self, strain: f64) -> f64 {
        let (x, y) = (&self.strain, &self.modulus_pa);
        match x.len() {
            0 => f64::NAN,
            1 => y[0],
            n => {
                if strain <= x[0] {
                    return y[0];
                }
                if strain >= x[n - 1] {
                    return y[n - 1];
                }
                let k = x.partition_point(|v| *v <= strain).clamp(1, n - 1);
                let t = (strain - x[k - 1]) / (x[k] - x[k - 1]);
                y[k - 1] + t * (y[k] - y[k - 1])
            }
        }
    }

    /// The integral of the modulus from 0 to `strain` (the stress of a curve of tangent
    /// moduli), Pa. Exact for the piecewise-linear curve with constant ends; no allocation
    /// (the MPM calls it per particle).
    pub fn integral(&self, strain: f64) -> f64 {
        self.integral_from_first_knot(strain) - self.integral_from_first_knot(0.0)
    }

    /// The strain at which [`Self::integral`] is `value`: the inverse of the integral, in
    /// closed form (on each piece the integral is a quadratic; outside the knots, linear).
    /// The moduli must be positive, as a card's are, so the integral increases.
    pub fn integral_inverse(&self, value: f64) -> f64 {
        let (k, m) = (&self.strain, &self.modulus_pa);
        let n = k.len();
        if n == 0 {
            return f64::NAN;
        }
        // In the coordinates of integral_from_first_knot.
        let target = value + self.integral_from_first_knot(0.0);
        if target <= 0.0 {
            return k[0] + target / m[0];
        }
        let mut total = 0.0;
        for i in 1..n {
            let piece = 0.5 * (m[i - 1] + m[i]) * (k[i] - k[i - 1]);
            if target <= total + piece {
                // m t + ½ s t² = Δ, the root near 0 in the form that does not cancel.
                let delta = target - total;
                let slope = (m[i] - m[i - 1]) / (k[i] - k[i - 1]);
                let root = (m[i - 1] * m[i - 1] + 2.0 * slope * delta).max(0.0).sqrt();
                return k[i - 1] + 2.0 * delta / (m[i - 1] + root);
            }
            total += piece;
        }
        k[n - 1] + (target - total) / m[n - 1]
    }

    /// ∫ from the first knot to x (signed).
    fn integral_from_first_knot(&self, x: f64) -> f64 {
        let (k, m) = (&self.strain, &self.modulus_pa);
        let n = k.len();
        if n == 0 {
            return f64::NAN;
        }
        if x <= k[0] {
            return m[0] * (x - k[0]);
        }
        let mut total = 0.0;
        for i in 1..n {
            if x <= k[i] {
                let t = x - k[i - 1];
                let slope = (m[i] - m[i - 1]) / (k[i] - k[i - 1]);
                return total + m[i - 1] * t + 0.5 * slope * t * t;
            }
            total += 0.5 * (m[i - 1] + m[i]) * (k[i] - k[i - 1]);
        }
        total + m[n - 1] * (x - k[n - 1])
    }
}

/// A power law M = M_ref (p / p_ref)^n.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PowerLaw {
    pub modulus_ref_pa: f64,
    pub p_ref_pa: f64,
    pub exponent: f64,
    /// R² of the log–log fit (absent with one pressure: the exponent is then 0, untold).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_squared: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::Curve;

    /// The closed-form inverse undoes the integral on every piece and beyond both ends.
    #[test]
    fn the_integral_inverse_undoes_the_integral() {
        let c = Curve {
            strain: vec![-0.002, 0.0, 0.01, 0.03, 0.031],
            modulus_pa: vec![3e6, 5e6, 2e7, 3e7, 1e7],
        };
        for i in 0..=400 {
            let x = -0.01 + 0.05 * i as f64 / 400.0;
            let back = c.integral_inverse(c.integral(x));
            assert!(
                (back - x).abs() <= 1e-12,
                "{x} -> {} -> {back}",
                c.integral(x)
            );
        }
        assert_eq!(c.integral_inverse(0.0), 0.0);
    }
}
