//! The MPM step as the equations read: the executable specification the fast path
//! ([`super::Solver`]) is checked against.
//!
//! Explicit MLS-MPM with APIC transfers (Hu et al., "A moving least squares material point
//! method with displacement discontinuity and two-way rigid body coupling", SIGGRAPH 2018;
//! in the spirit of Taichi's `mpm88`), quadratic B-splines on a uniform grid of cell size
//! `dx`, scalar f64 throughout, one particle after another. With `w_ip` the weight of node i
//! for particle p, `V_p⁰` and `m_p` its reference volume and mass, `τ_p` its Kirchhoff
//! stress (tension positive) and `C_p` its affine velocity field:
//!
//! ```text
//!   time step   Δt = CFL dx / (c + max_p |v_p|),  c = sqrt((B + 4/3 μ) / ρ)
//!   P2G         m_i = Σ_p w_ip m_p
//!               (m v)_i = Σ_p w_ip [m_p v_p + (m_p C_p − Δt V_p⁰ (4/dx²) τ_p)(x_i − x_p)]
//!   grid        v_i = (m v)_i / m_i + Δt g, then the colliders and the domain's walls
//!   G2P         v_p = Σ_i w_ip v_i,   C_p = (4/dx²) Σ_i w_ip v_i ⊗ (x_i − x_p),
//!               x_p ← x_p + Δt v_p,   F_E ← (I + Δt C_p) F_E,
//!               (F_E, τ_p) ← the return mapping of the card's law (`constitutive::update_from`)
//! ```
//!
//! The grid update is the fast path's ([`super::grid_update`]): the grid's damping, then each
//! collider in turn, then the domain's walls — on each face the nodes up to index 3 lose
//! their velocity into the face, with the wall friction — in axis order.
//!
//! What the fast path does differently, and why the two agree only to round-off: it keeps C
//! and τ in f32 (`Particles::c`, `Particles::tau`), takes the constitutive update in lanes
//! with an f32 middle, fuses the transfers' products and sums (FMA) and sums each node's
//! shares in another order (sorted by block and colour). None of that is physics; the
//! `mpm_reference` integration test states how far apart the two may drift.

use glam::{DMat3, DVec3, Mat3};

use super::collider::friction_response;
use super::constitutive::{self, Material};
use super::grid_update::wall_normal;
use super::{Collider, MpmError, Params, Particles, outside, timestep, weights};
use crate::math::outer;

/// The reference solver's state, particles in creation order (index = id).
pub struct Reference {
    pub params: Params,
    pub material: Material,
    pub colliders: Vec<Collider>,
    pub x: Vec<DVec3>,
    pub v: Vec<DVec3>,
    /// Affine velocity field C, 1/s.
    pub c: Vec<DMat3>,
    /// Elastic deformation gradient F_E.
    pub fe: Vec<DMat3>,
    /// Kirchhoff stress after the last return mapping, Pa.
    pub tau: Vec<DMat3>,
    /// Where each particle's eigen-solve starts (the last right singular vectors).
    pub basis: Vec<DMat3>,
    /// Cumulated plastic Hencky strain.
    pub plastic: Vec<f64>,
    pub volume_m3: f64,
    pub mass_kg: f64,
    /// Node mass and momentum (velocity after the grid update), x fastest.
    grid_m: Vec<f64>,
    grid_mv: Vec<DVec3>,
    pub time_s: f64,
    pub step: u64,
    pub dt: f64,
    /// Plastic dissipation so far, J.
    pub dissipated_j: f64,
}

impl Reference {
    /// A reference solver of `particles` (in creation order, by their ids), as
    /// [`super::Solver::new`] takes them.
    pub fn new(
        params: Params,
        material: Material,
        colliders: Vec<Collider>,
        particles: &Particles,
    ) -> Result<Self, MpmError> {
        // C and τ, which the particles keep in f32, as f64.
        let wide =
            |m: &[Mat3]| -> Vec<DMat3> { particles.by_id(m).iter().map(Mat3::as_dmat3).collect() };
        let s = Self {
            params,
            material,
            colliders,
            x: particles.by_id(&particles.x),
            v: particles.by_id(&particles.v),
            c: wide(&particles.c),
            fe: particles.by_id(&particles.fe),
            tau: wide(&particles.tau),
            basis: particles.by_id(&particles.basis),
            plastic: particles.by_id(&particles.plastic),
            volume_m3: particles.volume_m3,
            mass_kg: particles.mass_kg,
            grid_m: Vec::new(),
            grid_mv: Vec::new(),
            time_s: 0.0,
            step: 0,
            dt: 0.0,
            dissipated_j: 0.0,
        };
        match s.x.iter().position(|x| outside(&s.params, *x)) {
            Some(p) => Err(s.left_the_grid(p)),
            None => Ok(s),
        }
    }

    fn left_the_grid(&self, p: usize) -> MpmError {
        super::left_the_grid(&self.params, self.step, self.time_s, p, self.x[p])
    }

    /// One step (module doc).
    pub fn step(&mut self) -> Result<(), MpmError> {
        let speed2 = self
            .v
            .iter()
            .map(|v| v.length_squared())
            .fold(0.0, f64::max);
        self.dt = timestep::time_step_for(&self.params, &self.material, speed2);
        self.particle_to_grid();
        self.grid_update();
        let off = self.grid_to_particle();
        self.time_s += self.dt;
        self.step += 1;
        match off {
            Some(p) => Err(self.left_the_grid(p)),
            None => Ok(()),
        }
    }

    fn particle_to_grid(&mut self) {
        let n: usize = self.params.nodes().iter().product();
        self.grid_m = vec![0.0; n];
        self.grid_mv = vec![DVec3::ZERO; n];
        let (dt, dx, m_p) = (self.dt, self.params.dx_m, self.mass_kg);
        let stress_k = -dt * self.volume_m3 * 4.0 / (dx * dx);
        for p in 0..self.x.len() {
            let affine = self.c[p] * m_p + self.tau[p] * stress_k;
            let momentum = self.v[p] * m_p;
            for (i, w, d) in stencil(&self.params, self.x[p]) {
                self.grid_m[i] += w * m_p;
                self.grid_mv[i] += (momentum + affine * d) * w;
            }
        }
    }

    fn grid_update(&mut self) {
        let p = self.params;
        let nodes = p.nodes();
        let dt = self.dt;
        let colliders: Vec<_> = self
            .colliders
            .iter()
            .map(|c| c.at(self.time_s + dt))
            .collect();
        let damping = (1.0 - p.damping_per_s * dt).max(0.0);
        for k in 0..nodes[2] {
            for j in 0..nodes[1] {
                for i in 0..nodes[0] {
                    let n = node(&p, i, j, k);
                    let m = self.grid_m[n];
                    if m <= 0.0 {
                        self.grid_mv[n] = DVec3::ZERO;
                        continue;
                    }
                    let mut v = (self.grid_mv[n] / m + p.gravity_ms2 * dt) * damping;
                    let x = p.origin_m + DVec3::new(i as f64, j as f64, k as f64) * p.dx_m;
                    for c in &colliders {
                        v = c.collide(x, 0.25 * p.dx_m, v);
                    }
                    for (axis, at) in [i, j, k].into_iter().enumerate() {
                        let normal = wall_normal(at, nodes[axis]);
                        if normal != 0.0 {
                            let mut n_wall = DVec3::ZERO;
                            n_wall[axis] = normal;
                            v = friction_response(v, DVec3::ZERO, n_wall, p.wall_friction);
                        }
                    }
                    self.grid_mv[n] = v;
                }
            }
        }
    }

    /// G2P and the constitutive update; the first particle whose new position is off the
    /// grid, if any.
    fn grid_to_particle(&mut self) -> Option<usize> {
        let (dt, dx) = (self.dt, self.params.dx_m);
        let mut off = None;
        for p in 0..self.x.len() {
            let (mut v, mut c) = (DVec3::ZERO, DMat3::ZERO);
            for (i, w, d) in stencil(&self.params, self.x[p]) {
                let vi = self.grid_mv[i];
                v += vi * w;
                c += outer(vi, d) * (w * 4.0 / (dx * dx));
            }
            self.v[p] = v;
            self.c[p] = c;
            self.x[p] += v * dt;
            if off.is_none() && outside(&self.params, self.x[p]) {
                off = Some(p);
            }
            let trial = (DMat3::IDENTITY + c * dt) * self.fe[p];
            let u = constitutive::update_from(&self.material, trial, &mut self.basis[p]);
            self.fe[p] = u.fe;
            self.tau[p] = u.tau;
            self.plastic[p] += u.plastic_strain;
            self.dissipated_j += u.dissipation_jm3 * self.volume_m3;
        }
        off
    }

    /// Kinetic energy of the particles, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.mass_kg * self.v.iter().map(|v| v.length_squared()).sum::<f64>()
    }
}

/// Node index of grid coordinates (x fastest).
fn node(p: &Params, i: usize, j: usize, k: usize) -> usize {
    let n = p.nodes();
    i + n[0] * (j + n[1] * k)
}

/// The 27 nodes of the stencil of a particle at `x`: node index, weight `w_ip` (the product
/// of the quadratic B-spline [`weights`] along the three axes) and `x_i − x_p` (m).
fn stencil(p: &Params, x: DVec3) -> [(usize, f64, DVec3); 27] {
    let dx = p.dx_m;
    let r = (x - p.origin_m) / dx;
    let (bx, wx, fx) = weights(r.x);
    let (by, wy, fy) = weights(r.y);
    let (bz, wz, fz) = weights(r.z);
    std::array::from_fn(|n| {
        let (a, b, c) = (n % 3, (n / 3) % 3, n / 9);
        let i = node(p, bx as usize + a, by as usize + b, bz as usize + c);
        let w = wx[a] * wy[b] * wz[c];
        let d = DVec3::new(a as f64 - fx, b as f64 - fy, c as f64 - fz) * dx;
        (i, w, d)
    })
}
