//! Mixed stress/strain control of the periodic cell (docs/DESIGN.md stage 2).
//!
//! Each of the six independent components of the deformation rate (xx, yy, zz, xy, xz, yz)
//! is either imposed or servo-controlled to a target stress (tension positive, Pa). A
//! stress-controlled component follows a PI law in strain rate,
//!
//! ```text
//!   ε̇_k = (e_k + I_k / τ_i) / (K_k τ),    e_k = σ_target,k − σ_k,    I_k = ∫ e_k dt
//! ```
//!
//! with `K_k` the current tangent stiffness of the packing in that component,
//! `K_k = (1/|Ω|) Σ_c k_n (n_a l_b)²` over contact points (a, b the component's axes; the
//! affine stiffness), `τ` the response time and `τ_i = 4 τ` the integral time. The
//! proportional part alone would lag a loading ramp by `K τ ε̇` (the few-% shortfall of
//! YADE's PeriTriaxController); the integral part removes it. The rate is capped by
//! `max_rate · min(1, 20 |e| / |σ_target|)`, a cap that shrinks with the error, so the servo
//! slows down as it arrives instead of overshooting.
//!
//! Shear components are applied symmetrically (`L_ab = L_ba`): the cell does not spin.

use glam::DMat3;

use crate::dem::World;

/// How one component of the deformation rate is driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// Imposed strain rate, 1/s.
    Strain { rate_per_s: f64 },
    /// Servo-controlled to this stress, Pa (tension positive).
    Stress { target_pa: f64 },
}

/// Components in the order xx, yy, zz, xy, xz, yz.
pub const COMPONENTS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

/// The servo: drives, gains and integral state.
#[derive(Debug, Clone, PartialEq)]
pub struct MixedControl {
    pub drives: [Drive; 6],
    /// Largest strain rate the servo may ask for, 1/s.
    pub max_rate_per_s: f64,
    /// Response time τ, s.
    pub response_s: f64,
    /// Stress scale (Pa) of the error-dependent rate cap and the stiffness floor for targets
    /// near zero (a shear stress held at 0): typically the confining pressure.
    pub reference_pa: f64,
    integral: [f64; 6],
}

impl MixedControl {
    pub fn new(drives: [Drive; 6], max_rate_per_s: f64, response_s: f64) -> Self {
        Self {
            drives,
            max_rate_per_s,
            response_s,
            reference_pa: 0.0,
            integral: [0.0; 6],
        }
    }

    /// Isotropic stress `-p` on the three axes, no shear.
    pub fn isotropic(pressure_pa: f64, max_rate_per_s: f64, response_s: f64) -> Self {
        let s = Drive::Stress {
            target_pa: -pressure_pa,
        };
        let z = Drive::Strain { rate_per_s: 0.0 };
        Self::new([s, s, s, z, z, z], max_rate_per_s, response_s)
    }

    /// The velocity gradient for the next step from the world's current stress; `dt` is the
    /// step it will be applied over (for the integral).
    pub fn velocity_gradient(&mut self, world: &World, dt: f64) -> DMat3 {
        let sigma = crate::math::sym(world.stress());
        let stiffness = affine_stiffness(world);
        let mut l = DMat3::ZERO;
        for (c, &(a, b)) in COMPONENTS.iter().enumerate() {
            let rate = match self.drives[c] {
                Drive::Strain { rate_per_s } => rate_per_s,
                Drive::Stress { target_pa } => {
                    let e = target_pa - sigma.col(b)[a];
                    let reference = target_pa.abs().max(self.reference_pa);
                    let k = stiffness[c].max(1e-3 * reference.max(1.0));
                    let tau_i = 4.0 * self.response_s;
                    let scale = reference.max(1e-300);
                    let cap = self.max_rate_per_s * (20.0 * e.abs() / scale).min(1.0);
                    let raw = (e + (self.integral[c] + e * dt) / tau_i) / (k * self.response_s);
                    // Conditional integration: while the rate is capped (a loose packing far
                    // from its target) the integral does not wind up.
                    if raw.abs() <= cap {
                        self.integral[c] += e * dt;
                    }
                    raw.clamp(-cap, cap)
                }
            };
            let col = l.col_mut(b);
            col[a] = rate;
            if a != b {
                l.col_mut(a)[b] = rate;
            }
        }
        l
    }
}

impl MixedControl {
    /// The largest error of a servo-controlled component, |σ_target − σ| (Pa), 0 if none is
    /// servo-controlled.
    pub fn stress_error_pa(&self, world: &World) -> f64 {
        let sigma = crate::math::sym(world.stress());
        COMPONENTS
            .iter()
            .zip(&self.drives)
            .filter_map(|(&(a, b), d)| match *d {
                Drive::Stress { target_pa } => Some((target_pa - sigma.col(b)[a]).abs()),
                Drive::Strain { .. } => None,
            })
            .fold(0.0, f64::max)
    }
}

/// `K_k = (1/|Ω|) Σ k_n (n_a l_b)²` per component (module doc), Pa.
pub fn affine_stiffness(world: &World) -> [f64; 6] {
    let mut k = [0.0; 6];
    for p in world.pairs() {
        if p.points.is_empty() {
            continue;
        }
        let l = world.bodies[p.key.j as usize].position_m + world.cell.shift(p.key.n.vec())
            - world.bodies[p.key.i as usize].position_m;
        for q in &p.points {
            let (_, kn, _, _) = world.model.stiffness(q.overlap.depth_m, q.overlap.radius_m);
            let n = q.overlap.normal;
            for (c, &(a, b)) in COMPONENTS.iter().enumerate() {
                k[c] += kn * (n[a] * l[b]).powi(2);
            }
        }
    }
    let v = world.cell.volume_m3();
    k.map(|x| x / v)
}
