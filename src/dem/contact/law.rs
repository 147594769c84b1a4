//! Contact laws: how force follows from a touch and its history (YADE's "law" functor).
//!
//! Normal force on j along the normal n (from i to j), never attractive:
//! `f_n = max(0, f_el(δ) - c v_n)`, with `v_n` the normal relative velocity (positive when
//! separating) and the dashpot `c = 2 ζ sqrt(m* k_n(δ))` on the current normal stiffness.
//! - **linear spring–dashpot**: `f_el = k_n δ`, tangential stiffness `k_t`;
//! - **Hertz–Mindlin**: `f_el = 4/3 E* sqrt(R*) δ^{3/2}`, `k_n = 2 E* sqrt(R* δ)`,
//!   `k_t = 8 G* sqrt(R* δ)`, with `E* = E / (2 (1 - ν²))`, `G* = G / (2 (2 - ν))`,
//!   `G = E / (2 (1 + ν))` for two grains of one material.
//!
//! The damping ratio ζ is not the textbook `-ln e / sqrt(π² + ln² e)`: that holds only for a
//! linear dashpot that may pull. It is found once, by bisection on the dimensionless impact
//! (which for both laws does not depend on the impact speed), so that a head-on collision of
//! this law with its force cut at zero returns exactly the coefficient of restitution `e`.
//!
//! Tangential force: an incremental spring per contact point. Each step the stored force is
//! turned into the current tangent plane (projected and rescaled, so rotation stores no
//! energy), loaded by `-k_t v_t dt`, and capped at `μ f_n` (Coulomb); the work of the slip is
//! `μ f_n (|f_trial| - μ f_n) / k_t`. Elastic energy stored: normal `∫ f_el dδ`, tangential
//! `|f_t|² / (2 k_t)`. (With Hertz–Mindlin `k_t` changes with δ, so the tangential energy of
//! a sticking contact is not exactly conserved as δ changes: a known approximation.)

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::geometry::Touch;

/// The force law and its stiffness parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "lowercase", deny_unknown_fields)]
pub enum Law {
    /// Linear spring–dashpot: normal and tangential stiffness, N/m.
    Linear { kn_npm: f64, kt_npm: f64 },
    /// Hertz–Mindlin: grain Young's modulus (Pa) and Poisson ratio.
    Hertz { youngs_pa: f64, poisson: f64 },
}

/// A contact model: law, Coulomb friction, restitution, and the damping ratio it implies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactModel {
    pub law: Law,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
    /// Coefficient of restitution of a head-on collision, in (0, 1].
    pub restitution: f64,
    damping_ratio: f64,
}

/// What one contact point did this step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PointForce {
    /// Force on j (−force on i), N.
    pub force_n: DVec3,
    /// Elastic energy stored now, J.
    pub elastic_j: f64,
    /// Energy dissipated by Coulomb slip this step, J.
    pub slip_j: f64,
    /// Energy dissipated by the normal dashpot this step, J.
    pub damping_j: f64,
    /// Whether the tangential force sits on the Coulomb cap.
    pub sliding: bool,
}

impl ContactModel {
    pub fn new(law: Law, friction: f64, restitution: f64) -> Self {
        let exponent = match law {
            Law::Linear { .. } => 1.0,
            Law::Hertz { .. } => 1.5,
        };
        Self {
            law,
            friction,
            restitution,
            damping_ratio: damping_ratio_for(restitution, exponent),
        }
    }

    /// The calibrated damping ratio ζ (module doc).
    pub fn damping_ratio(&self) -> f64 {
        self.damping_ratio
    }

    /// (elastic normal force N, normal stiffness N/m, tangential stiffness N/m, normal elastic
    /// energy J) at overlap `d` and effective radius `r`.
    pub fn stiffness(&self, d: f64, r: f64) -> (f64, f64, f64, f64) {
        match self.law {
            Law::Linear { kn_npm, kt_npm } => (kn_npm * d, kn_npm, kt_npm, 0.5 * kn_npm * d * d),
            Law::Hertz { youngs_pa, poisson } => {
                let e_star = youngs_pa / (2.0 * (1.0 - poisson * poisson));
                let g = youngs_pa / (2.0 * (1.0 + poisson));
                let g_star = g / (2.0 * (2.0 - poisson));
                let root = (r * d).sqrt();
                let k = 4.0 / 3.0 * e_star * r.sqrt();
                let f = k * d * d.sqrt();
                (f, 2.0 * e_star * root, 8.0 * g_star * root, 0.4 * f * d)
            }
        }
    }

    /// The largest normal stiffness expected at overlap `d` and radius `r`, N/m (for the
    /// time step).
    pub fn max_stiffness(&self, d: f64, r: f64) -> f64 {
        let (_, kn, kt, _) = self.stiffness(d, r);
        kn.max(kt)
    }

    /// Advance one contact point by `dt`: `v_rel` is the velocity of j's material point minus
    /// i's at the contact, `m_eff` the reduced mass (kg), `ft` the stored tangential force
    /// (updated in place).
    pub fn force(
        &self,
        t: &Touch,
        v_rel: DVec3,
        m_eff: f64,
        dt: f64,
        ft: &mut DVec3,
    ) -> PointForce {
        let n = t.normal;
        let (f_el, kn, kt, e_n) = self.stiffness(t.overlap_m, t.radius_m);
        let vn = v_rel.dot(n);
        let c = 2.0 * self.damping_ratio * (m_eff * kn).sqrt();
        let fn_total = (f_el - c * vn).max(0.0);
        let damping_j = -(fn_total - f_el) * vn * dt;

        // Tangential spring: turn into the new tangent plane, load, cap.
        let mag = ft.length();
        let mut f = *ft - n * ft.dot(n);
        let m2 = f.length();
        if m2 > 0.0 {
            f *= mag / m2;
        }
        let vt = v_rel - n * vn;
        f -= vt * (kt * dt);
        let cap = self.friction * fn_total;
        let trial = f.length();
        let mut slip_j = 0.0;
        let sliding = trial > cap;
        if sliding {
            slip_j = cap * (trial - cap) / kt;
            f = if trial > 0.0 {
                f * (cap / trial)
            } else {
                DVec3::ZERO
            };
        }
        *ft = f;
        PointForce {
            force_n: n * fn_total + f,
            elastic_j: e_n + f.length_squared() / (2.0 * kt),
            slip_j,
            damping_j,
            sliding,
        }
    }

    /// Re-cap a stored tangential force after a change of friction (the viewer's slider):
    /// returns the energy released by the slip, J — all the spring energy above the new cap,
    /// `(|f_t|² − cap²) / (2 k_t)`, since nothing moves while the cap drops.
    pub fn recap(&self, t: &Touch, ft: &mut DVec3) -> f64 {
        let (f_el, _, kt, _) = self.stiffness(t.overlap_m, t.radius_m);
        let cap = self.friction * f_el;
        let m = ft.length();
        if m > cap {
            *ft *= cap / m;
            (m * m - cap * cap) / (2.0 * kt)
        } else {
            0.0
        }
    }
}

/// Damping ratio ζ that gives restitution `e` for `f = x^p + 2 ζ sqrt(p) x^((p-1)/2) x'`
/// (dimensionless: unit mass, unit stiffness, unit impact speed), force cut at zero.
pub fn damping_ratio_for(e: f64, p: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0f64, 20.0f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if restitution_of(mid, p) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The restitution of the dimensionless impact with damping ratio `zeta` (RK4).
pub fn restitution_of(zeta: f64, p: f64) -> f64 {
    let accel = |x: f64, v: f64| -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        let k = p * x.powf(p - 1.0);
        -(x.powf(p) + 2.0 * zeta * k.sqrt() * v).max(0.0)
    };
    let (mut x, mut v) = (0.0f64, 1.0f64);
    let h = 2e-4;
    for _ in 0..2_000_000 {
        let (k1x, k1v) = (v, accel(x, v));
        let (k2x, k2v) = (
            v + 0.5 * h * k1v,
            accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v),
        );
        let (k3x, k3v) = (
            v + 0.5 * h * k2v,
            accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v),
        );
        let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if xn <= 0.0 && vn < 0.0 {
            return -vn;
        }
        x = xn;
        v = vn;
    }
    0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undamped_impact_is_elastic_and_damping_is_monotone() {
        assert!((restitution_of(0.0, 1.0) - 1.0).abs() < 1e-6);
        assert!((restitution_of(0.0, 1.5) - 1.0).abs() < 1e-6);
        let e1 = restitution_of(0.1, 1.0);
        let e2 = restitution_of(0.2, 1.0);
        assert!(e1 > e2 && e2 > 0.0);
        // The calibration inverts the impact for either law.
        for e in [0.3, 0.5, 0.9] {
            for p in [1.0, 1.5] {
                let z = damping_ratio_for(e, p);
                assert!((restitution_of(z, p) - e).abs() < 1e-6, "e {e} p {p}");
            }
        }
    }
}
