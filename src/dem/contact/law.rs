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
//! turned into the current tangent plane by the rotation that takes the last step's normal
//! `a` to this step's `b` (Rodrigues: `R v = (a·b) v + k × v + (k·v) k / (1 + a·b)` with
//! `k = a × b`; a rotation, so turning stores no energy; where the two normals are more than
//! about 8° apart — a restored history, whose old normal is not known — the force is
//! projected onto the plane and rescaled to its length instead), loaded by `-k_t v_t dt`, and capped at `μ f_n` (Coulomb); the work of the slip is
//! `μ f_n (|f_trial| - μ f_n) / k_t`. Elastic energy stored: normal `∫ f_el dδ`, tangential
//! `|f_t|² / (2 k_t)`. (With Hertz–Mindlin `k_t` changes with δ, so the tangential energy of
//! a sticking contact is not exactly conserved as δ changes: a known approximation.)
//!
//! [`ContactModel::force`] is one point; [`ContactModel::force_lanes`] the same law over
//! [`LANES`] points in vector instructions, bit for bit the same where it applies.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::geometry::Overlap;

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
/// Made only through [`ContactModel::new`], which checks it, so a model is always valid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactModel {
    law: Law,
    /// Coulomb friction coefficient μ.
    friction: f64,
    /// Coefficient of restitution of a head-on collision, in (0, 1].
    restitution: f64,
    damping_ratio: f64,
    /// 2 ζ sqrt(k_n) of the linear law (its dashpot is c = this · sqrt(m*)), 0 for Hertz.
    linear_damping_root: f64,
}

/// What one contact point did this step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PointForce {
    /// Force on j (−force on i), N.
    pub force_n: DVec3,
    /// Energy dissipated by Coulomb slip this step, J.
    pub slip_j: f64,
    /// Energy dissipated by the normal dashpot this step, J.
    pub damping_j: f64,
    /// Whether the tangential force sits on the Coulomb cap.
    pub sliding: bool,
}

/// Why a contact model cannot be made: the key (as a scene names it) and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("contact.{key} must be {must}, got {value}")]
pub struct ContactError {
    pub key: &'static str,
    pub must: &'static str,
    pub value: f64,
}

impl ContactModel {
    /// A model of `law` with Coulomb friction `friction` (finite, ≥ 0) and coefficient of
    /// restitution `restitution` (in (0, 1]); the law's stiffnesses finite and positive, a
    /// Hertz law's Poisson ratio in (−1, ½).
    pub fn new(law: Law, friction: f64, restitution: f64) -> Result<Self, ContactError> {
        let check = |ok: bool, key, must, value| {
            if ok {
                Ok(())
            } else {
                Err(ContactError { key, must, value })
            }
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        match law {
            Law::Linear { kn_npm, kt_npm } => {
                check(positive(kn_npm), "kn_npm", "positive", kn_npm)?;
                check(positive(kt_npm), "kt_npm", "positive", kt_npm)?;
            }
            Law::Hertz { youngs_pa, poisson } => {
                check(positive(youngs_pa), "youngs_pa", "positive", youngs_pa)?;
                let ok = poisson > -1.0 && poisson < 0.5;
                check(ok, "poisson", "in (-1, 0.5)", poisson)?;
            }
        }
        let ok = friction >= 0.0 && friction.is_finite();
        check(ok, "friction", ">= 0", friction)?;
        let ok = restitution > 0.0 && restitution <= 1.0;
        check(ok, "restitution", "in (0, 1]", restitution)?;
        Ok(Self::checked(law, friction, restitution))
    }

    fn checked(law: Law, friction: f64, restitution: f64) -> Self {
        let exponent = match law {
            Law::Linear { .. } => 1.0,
            Law::Hertz { .. } => 1.5,
        };
        let damping_ratio = damping_ratio_for(restitution, exponent);
        let linear_damping_root = match law {
            Law::Linear { kn_npm, .. } => 2.0 * damping_ratio * kn_npm.sqrt(),
            Law::Hertz { .. } => 0.0,
        };
        Self {
            law,
            friction,
            restitution,
            damping_ratio,
            linear_damping_root,
        }
    }

    pub fn law(&self) -> Law {
        self.law
    }

    /// Coulomb friction coefficient μ.
    pub fn friction(&self) -> f64 {
        self.friction
    }

    /// Coefficient of restitution of a head-on collision.
    pub fn restitution(&self) -> f64 {
        self.restitution
    }

    /// The same model with friction `mu` (a negative or NaN one taken as 0): the damping
    /// does not depend on it.
    pub fn with_friction(self, mu: f64) -> Self {
        Self {
            friction: mu.max(0.0),
            ..self
        }
    }

    /// The calibrated damping ratio ζ (module doc).
    pub fn damping_ratio(&self) -> f64 {
        self.damping_ratio
    }

    /// (elastic normal force N, normal stiffness N/m, tangential stiffness N/m, normal elastic
    /// energy J) at overlap `d` and effective radius `r`.
    #[inline]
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
    /// i's at the contact, `sqrt_m_eff` the square root of the reduced mass (kg^½, computed
    /// once per pair of grain kinds by the caller), `ft` the stored tangential force (updated
    /// in place), `n_old` the normal it was stored in (zero if not known).
    ///
    /// This is the innermost loop of the DEM: no square root here for a linear contact that
    /// sticks (the turn is a rotation, the linear dashpot's root is taken once, the Coulomb
    /// test compares squares), one for a Hertz dashpot, one more when the point slides.
    #[inline]
    pub fn force(
        &self,
        t: &Overlap,
        n_old: DVec3,
        v_rel: DVec3,
        sqrt_m_eff: f64,
        dt: f64,
        ft: &mut DVec3,
    ) -> PointForce {
        let n = t.normal;
        let (f_el, kn, kt, _) = self.stiffness(t.depth_m, t.radius_m);
        let vn = v_rel.dot(n);
        let c = match self.law {
            Law::Linear { .. } => self.linear_damping_root * sqrt_m_eff,
            Law::Hertz { .. } => 2.0 * self.damping_ratio * sqrt_m_eff * kn.sqrt(),
        };
        let fn_total = (f_el - c * vn).max(0.0);
        let damping_j = -(fn_total - f_el) * vn * dt;

        // Tangential spring: turn into the new tangent plane (same length), load, cap.
        let mut f = turn_into_plane(*ft, n_old, n);
        let vt = v_rel - n * vn;
        f -= vt * (kt * dt);
        let cap = self.friction * fn_total;
        let trial2 = f.length_squared();
        let sliding = trial2 > cap * cap;
        let mut slip_j = 0.0;
        if sliding {
            let trial = trial2.sqrt();
            slip_j = cap * (trial - cap) / kt;
            f *= cap / trial;
        }
        *ft = f;
        PointForce {
            force_n: n * fn_total + f,
            slip_j,
            damping_j,
            sliding,
        }
    }

    /// Re-cap a stored tangential force after a change of friction (the viewer's slider):
    /// returns the energy released by the slip, J — all the spring energy above the new cap,
    /// `(|f_t|² − cap²) / (2 k_t)`, since nothing moves while the cap drops.
    pub fn recap(&self, t: &Overlap, ft: &mut DVec3) -> f64 {
        let (f_el, _, kt, _) = self.stiffness(t.depth_m, t.radius_m);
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

/// The tangential force `f` (lying in the plane normal to `a`) turned into the plane normal to
/// `b` (module doc): rotated from `a` to `b` when they are close, else projected and rescaled.
/// The result is projected once more, so round-off does not accumulate a normal part.
#[inline]
pub fn turn_into_plane(f: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let c = a.dot(b);
    let turned = if c > 0.99 {
        rodrigues(f, a, b, c)
    } else {
        let mag2 = f.length_squared();
        let p = f - b * f.dot(b);
        let m2 = p.length_squared();
        if m2 > 0.0 { p * (mag2 / m2).sqrt() } else { p }
    };
    turned - b * turned.dot(b)
}

/// `f` turned by the least rotation taking the unit vector `a` to `b`, with `c = a · b`
/// (module doc), not yet projected. Shared by [`turn_into_plane`] and the force lanes, where
/// the compiler makes the series test a select.
#[inline(always)]
fn rodrigues(f: DVec3, a: DVec3, b: DVec3, c: f64) -> DVec3 {
    let k = a.cross(b);
    // 1/(1 + c) = ½/(1 − e/2) with e = 1 − c: a short series when the turn is small (the
    // usual step turns by far less than a milliradian, e < 1e-6), exact to round-off.
    let e = 1.0 - c;
    let inv = if e < 1e-4 {
        0.5 * (1.0 + 0.5 * e * (1.0 + 0.5 * e * (1.0 + 0.5 * e)))
    } else {
        1.0 / (1.0 + c)
    };
    f * c + k.cross(f) + k * (k.dot(f) * inv)
}

/// Damping ratio ζ that gives restitution `e` for `f = x^p + 2 ζ sqrt(p) x^((p-1)/2) x'`
/// (dimensionless: unit mass, unit stiffness, unit impact speed), force cut at zero.
///
/// The bisection integrates about 60 impacts (about 0.1 s), and every contact model calls
/// this: results are kept for the process, keyed by the bits of `e` and `p`.
pub fn damping_ratio_for(e: f64, p: f64) -> f64 {
    use std::sync::Mutex;
    static KNOWN: Mutex<Vec<((u64, u64), f64)>> = Mutex::new(Vec::new());
    let key = (e.to_bits(), p.to_bits());
    let known = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(&(_, z)) = known.iter().find(|(q, _)| *q == key) {
        return z;
    }
    drop(known);
    let z = bisect_damping_ratio(e, p);
    KNOWN
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push((key, z));
    z
}

/// [`damping_ratio_for`] without the memory.
fn bisect_damping_ratio(e: f64, p: f64) -> f64 {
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

/// Lanes of [`ContactModel::force_lanes`]: one contact point per lane, in structure-of-arrays
/// form so the force law runs as vector instructions over [`LANES`] points at once.
pub const LANES: usize = 8;

/// The inputs of [`ContactModel::force_lanes`], one contact point per lane (as for
/// [`ContactModel::force`]: normal, old normal, relative velocity, overlap, effective radius,
/// root of the reduced mass, stored tangential force). Unused lanes must hold a harmless
/// point (see [`Lanes::idle`]).
#[derive(Debug, Clone, Copy)]
pub struct Lanes {
    pub n: [[f64; LANES]; 3],
    pub n_old: [[f64; LANES]; 3],
    pub v: [[f64; LANES]; 3],
    pub ft: [[f64; LANES]; 3],
    pub overlap: [f64; LANES],
    pub radius: [f64; LANES],
    pub sqrt_m: [f64; LANES],
}

/// What [`ContactModel::force_lanes`] gives per lane. `exact[l]` is false where the normal
/// turned by more than the Rodrigues branch covers (a restored history, or a turn of more
/// than about 8° in a step): those lanes must be redone by [`ContactModel::force`].
#[derive(Debug, Clone, Copy)]
pub struct LanesOut {
    pub f: [[f64; LANES]; 3],
    pub ft: [[f64; LANES]; 3],
    pub slip: [f64; LANES],
    pub damping: [f64; LANES],
    pub exact: [bool; LANES],
}

impl Lanes {
    /// All lanes idle: a point of no overlap, no motion and no history (force zero).
    pub fn idle() -> Self {
        Self {
            n: [[0.0; LANES], [0.0; LANES], [1.0; LANES]],
            n_old: [[0.0; LANES], [0.0; LANES], [1.0; LANES]],
            v: [[0.0; LANES]; 3],
            ft: [[0.0; LANES]; 3],
            overlap: [0.0; LANES],
            radius: [1.0; LANES],
            sqrt_m: [0.0; LANES],
        }
    }

    /// Lanes `from..` idle, as in [`Lanes::idle`].
    pub fn idle_from(&mut self, from: usize) {
        let idle = Self::idle();
        for l in from..LANES {
            for c in 0..3 {
                self.n[c][l] = idle.n[c][l];
                self.n_old[c][l] = idle.n_old[c][l];
                self.v[c][l] = idle.v[c][l];
                self.ft[c][l] = idle.ft[c][l];
            }
            self.overlap[l] = idle.overlap[l];
            self.radius[l] = idle.radius[l];
            self.sqrt_m[l] = idle.sqrt_m[l];
        }
    }

    /// Put one point in lane `l`.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn set(
        &mut self,
        l: usize,
        n: DVec3,
        n_old: DVec3,
        v: DVec3,
        ft: DVec3,
        overlap: f64,
        radius: f64,
        sqrt_m: f64,
    ) {
        for c in 0..3 {
            self.n[c][l] = n[c];
            self.n_old[c][l] = n_old[c];
            self.v[c][l] = v[c];
            self.ft[c][l] = ft[c];
        }
        self.overlap[l] = overlap;
        self.radius[l] = radius;
        self.sqrt_m[l] = sqrt_m;
    }

    /// The old normal of lane `l`.
    pub fn n_old(&self, l: usize) -> DVec3 {
        DVec3::new(self.n_old[0][l], self.n_old[1][l], self.n_old[2][l])
    }
    /// The relative velocity of lane `l`.
    pub fn v(&self, l: usize) -> DVec3 {
        DVec3::new(self.v[0][l], self.v[1][l], self.v[2][l])
    }
}

impl LanesOut {
    /// All zero, to be overwritten by [`ContactModel::force_lanes`].
    pub fn zeroed() -> Self {
        Self {
            f: [[0.0; LANES]; 3],
            ft: [[0.0; LANES]; 3],
            slip: [0.0; LANES],
            damping: [0.0; LANES],
            exact: [false; LANES],
        }
    }

    pub fn force(&self, l: usize) -> DVec3 {
        DVec3::new(self.f[0][l], self.f[1][l], self.f[2][l])
    }
    pub fn tangential(&self, l: usize) -> DVec3 {
        DVec3::new(self.ft[0][l], self.ft[1][l], self.ft[2][l])
    }
}

impl ContactModel {
    /// [`ContactModel::force`] over [`LANES`] points at once, written without branches so
    /// the compiler turns the lane loop into vector instructions (AVX2 where the processor
    /// has it, chosen at run time). Per lane it does the same operations in the same order
    /// as `force`, so where `exact` it gives the same bits; the Coulomb cap and the series
    /// of the turn are selects, computed for every lane (a square root and two divisions a
    /// point whether it slides or not: four points for the price of one).
    ///
    /// Every lane of `out` is overwritten: a caller keeps one `LanesOut` for a whole loop
    /// (a fresh one per call is a 520-byte clear each time).
    pub fn force_lanes(&self, dt: f64, lanes: &Lanes, out: &mut LanesOut) {
        #[cfg(target_arch = "x86_64")]
        if crate::math::has_avx2() {
            #[target_feature(enable = "avx2")]
            fn avx2(model: &ContactModel, dt: f64, lanes: &Lanes, out: &mut LanesOut) {
                model.force_lanes_body(dt, lanes, out)
            }
            // SAFETY: the processor has AVX2.
            return unsafe { avx2(self, dt, lanes, out) };
        }
        self.force_lanes_body(dt, lanes, out)
    }

    #[inline(always)]
    fn force_lanes_body(&self, dt: f64, lanes: &Lanes, out: &mut LanesOut) {
        match self.law {
            Law::Linear { kn_npm, kt_npm } => {
                let root = self.linear_damping_root;
                lane_loop(self.friction, dt, lanes, out, |d, _, m| {
                    (kn_npm * d, kt_npm, root * m)
                })
            }
            Law::Hertz { .. } => {
                let zeta2 = 2.0 * self.damping_ratio;
                lane_loop(self.friction, dt, lanes, out, |d, r, m| {
                    let (f_el, kn, kt, _) = self.stiffness(d, r);
                    (f_el, kt, zeta2 * m * kn.sqrt())
                })
            }
        }
    }
}

/// The lane loop of [`ContactModel::force_lanes`]. `law(overlap, radius, sqrt_m)` gives the
/// elastic normal force, the tangential stiffness and the dashpot coefficient c.
#[inline(always)]
fn lane_loop(
    mu: f64,
    dt: f64,
    a: &Lanes,
    o: &mut LanesOut,
    law: impl Fn(f64, f64, f64) -> (f64, f64, f64),
) {
    for l in 0..LANES {
        let n = DVec3::new(a.n[0][l], a.n[1][l], a.n[2][l]);
        let n_old = DVec3::new(a.n_old[0][l], a.n_old[1][l], a.n_old[2][l]);
        let v = DVec3::new(a.v[0][l], a.v[1][l], a.v[2][l]);
        let ft = DVec3::new(a.ft[0][l], a.ft[1][l], a.ft[2][l]);
        let d = a.overlap[l];
        let (f_el, kt, c) = law(d, a.radius[l], a.sqrt_m[l]);
        let vn = v.dot(n);
        let fn_total = (f_el - c * vn).max(0.0);
        let damping_j = -(fn_total - f_el) * vn * dt;
        // The Rodrigues branch of `turn_into_plane`; lanes it does not cover are not `exact`.
        let cs = n_old.dot(n);
        let turned = rodrigues(ft, n_old, n, cs);
        let mut f = turned - n * turned.dot(n);
        let vt = v - n * vn;
        f -= vt * (kt * dt);
        let cap = mu * fn_total;
        let trial2 = f.length_squared();
        let sliding = trial2 > cap * cap;
        let trial = trial2.sqrt();
        let slip_j = if sliding {
            cap * (trial - cap) / kt
        } else {
            0.0
        };
        let scale = if sliding { cap / trial } else { 1.0 };
        f *= scale;
        let total = n * fn_total + f;
        for c in 0..3 {
            o.f[c][l] = total[c];
            o.ft[c][l] = f[c];
        }
        o.slip[l] = slip_j;
        o.damping[l] = damping_j;
        o.exact[l] = cs > 0.99;
    }
}

/// The dimensionless contact stiffness κ of grains of equivalent radius `r_eq` at pressure
/// `p` (Agnolin & Roux 2007): linear `κ = k_n / (2 r_eq p)`, Hertz
/// `κ = (E / ((1 − ν²) p))^(2/3)`. The overlaps are about `d / κ` (d = 2 r_eq).
pub fn stiffness_number(law: Law, r_eq: f64, p: f64) -> f64 {
    match law {
        Law::Linear { kn_npm, .. } => kn_npm / (2.0 * r_eq * p),
        Law::Hertz { youngs_pa, poisson } => {
            (youngs_pa / ((1.0 - poisson * poisson) * p)).powf(2.0 / 3.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turning_the_spring_keeps_its_length_and_plane() {
        let a = DVec3::new(0.3, -0.2, 0.9).normalize();
        let f = a.any_orthonormal_vector() * 2.5 + a.cross(DVec3::X).normalize() * 0.7;
        // A small turn takes the rotation, a large one (a lost history) the projection.
        for (angle, axis) in [
            (1e-3, DVec3::Y),
            (0.05, DVec3::new(1.0, 1.0, 0.0)),
            (0.9, DVec3::Z),
        ] {
            let b = glam::DQuat::from_axis_angle(axis.normalize(), angle) * a;
            let g = turn_into_plane(f, a, b);
            assert!(
                (g.length() - f.length()).abs() < 1e-12 * f.length(),
                "{angle}"
            );
            assert!(g.dot(b).abs() < 1e-13 * f.length(), "{angle}");
        }
        // The small turn is the least rotation taking a to b: about a × b, so a rotation
        // about an axis normal to a takes f where it takes a.
        let axis = a.cross(DVec3::new(0.2, 1.0, -0.4)).normalize();
        let q = glam::DQuat::from_axis_angle(axis, 0.02);
        let g = turn_into_plane(f, a, q * a);
        assert!((g - q * f).length() < 1e-12 * f.length(), "{g} {}", q * f);
        // An unknown old normal: projected and rescaled.
        let g = turn_into_plane(f, DVec3::ZERO, a);
        assert!((g - f).length() < 1e-12 * f.length());
    }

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

    /// A model is checked once, where it is made: each bad value is refused, naming its key.
    #[test]
    fn a_model_is_made_valid_or_not_at_all() {
        let linear = Law::Linear {
            kn_npm: 1e5,
            kt_npm: 3e4,
        };
        let hertz = |poisson| Law::Hertz {
            youngs_pa: 1e8,
            poisson,
        };
        assert!(ContactModel::new(linear, 0.5, 0.5).is_ok());
        let key = |law, mu, e| ContactModel::new(law, mu, e).unwrap_err().key;
        assert_eq!(key(linear, -0.1, 0.5), "friction");
        assert_eq!(key(linear, f64::NAN, 0.5), "friction");
        assert_eq!(key(linear, 0.5, 0.0), "restitution");
        assert_eq!(key(linear, 0.5, 1.5), "restitution");
        let soft = Law::Linear {
            kn_npm: 0.0,
            kt_npm: 3e4,
        };
        assert_eq!(key(soft, 0.5, 0.5), "kn_npm");
        assert_eq!(key(hertz(0.5), 0.5, 0.5), "poisson");
        let e = ContactModel::new(linear, 0.5, 2.0).unwrap_err().to_string();
        assert_eq!(e, "contact.restitution must be in (0, 1], got 2");
        let m = ContactModel::new(linear, 0.5, 0.5).unwrap();
        assert_eq!(m.with_friction(-1.0).friction(), 0.0);
        assert_eq!(m.with_friction(0.3).damping_ratio(), m.damping_ratio());
    }

    #[test]
    fn a_remembered_damping_ratio_is_the_one_for_its_own_restitution_and_law() {
        // Interleaved, so an entry found under the wrong key would show.
        for _ in 0..2 {
            for (e, p) in [(0.5, 1.0), (0.5, 1.5), (0.7, 1.0)] {
                assert_eq!(
                    damping_ratio_for(e, p),
                    bisect_damping_ratio(e, p),
                    "{e} {p}"
                );
            }
        }
        assert_ne!(damping_ratio_for(0.5, 1.0), damping_ratio_for(0.5, 1.5));
    }

    #[test]
    fn the_lanes_give_the_bits_of_the_scalar_law() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let unit = |rng: &mut rand_chacha::ChaCha8Rng| {
            DVec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize()
        };
        for law in [
            Law::Linear {
                kn_npm: 1e5,
                kt_npm: 3e4,
            },
            Law::Hertz {
                youngs_pa: 1e8,
                poisson: 0.25,
            },
        ] {
            let model = ContactModel::new(law, 0.5, 0.6).unwrap();
            let dt = 1e-6;
            let (mut slid, mut stuck, mut redo) = (0, 0, 0);
            for round in 0..20 {
                let mut lanes = Lanes::idle();
                let mut cases = Vec::new();
                // A short last round leaves idle lanes.
                let used = if round == 19 { 3 } else { LANES };
                for l in 0..used {
                    let n = unit(&mut rng);
                    // Mostly a small turn of the normal; now and then a lost history.
                    let n_old = if rng.random_bool(0.1) {
                        DVec3::ZERO
                    } else {
                        (n + unit(&mut rng) * rng.random_range(0.0..0.02)).normalize()
                    };
                    let ft = (unit(&mut rng) - n_old * unit(&mut rng).dot(n_old))
                        * rng.random_range(0.0..8.0);
                    let ft = ft - n_old * ft.dot(n_old);
                    let v = unit(&mut rng) * rng.random_range(0.0..2.0);
                    let (overlap, radius) = (rng.random_range(1e-6..1e-4), 5e-4);
                    let sqrt_m = rng.random_range(1e-3..1e-2);
                    lanes.set(l, n, n_old, v, ft, overlap, radius, sqrt_m);
                    cases.push((n, n_old, v, ft, overlap, radius, sqrt_m));
                }
                let mut out = LanesOut::zeroed();
                model.force_lanes(dt, &lanes, &mut out);
                for (l, &(n, n_old, v, ft, overlap, radius, sqrt_m)) in cases.iter().enumerate() {
                    let touch = Overlap {
                        normal: n,
                        depth_m: overlap,
                        radius_m: radius,
                    };
                    let mut ft_scalar = ft;
                    let pf = model.force(&touch, n_old, v, sqrt_m, dt, &mut ft_scalar);
                    if !out.exact[l] {
                        assert!(n_old.dot(n) <= 0.99);
                        redo += 1;
                        continue;
                    }
                    if pf.sliding {
                        slid += 1;
                    } else {
                        stuck += 1;
                    }
                    assert_eq!(out.force(l), pf.force_n, "{law:?} lane {l}");
                    assert_eq!(out.tangential(l), ft_scalar, "{law:?} lane {l}");
                    assert_eq!(out.slip[l], pf.slip_j);
                    assert_eq!(out.damping[l], pf.damping_j);
                }
                for l in used..LANES {
                    assert_eq!(out.force(l), DVec3::ZERO, "an idle lane has no force");
                }
            }
            assert!(slid > 5 && stuck > 5 && redo > 5, "{slid} {stuck} {redo}");
        }
    }
}
