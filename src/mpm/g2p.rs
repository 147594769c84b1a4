//! Grid to particle: APIC velocity and affine field,
//!
//! ```text
//!   v_p = Σ w_ip v_i,   C_p = (4/dx²) Σ w_ip v_i ⊗ (x_i − x_p),   x_p += Δt v_p,
//!   F_E ← (I + Δt C_p) F_E, then the return mapping (constitutive)
//! ```
//!
//! in parallel over particles (each writes only its own state). Returns the plastic
//! dissipation of the step (J) and the time spent in the constitutive update.

use std::time::Instant;

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::constitutive;
use super::{Solver, weights};
use crate::math::outer;

pub fn grid_to_particle(s: &mut Solver) -> (f64, f64) {
    let p = s.params;
    let nodes = p.nodes();
    let (nx, ny) = (nodes[0], nodes[1]);
    let inv_dx = 1.0 / p.dx_m;
    let dt = s.dt;
    let grid_v = &s.grid.momentum;
    let material = &s.material;
    let vol = s.particles.volume_m3;
    let parts = &mut s.particles;
    let (dissipated, constitutive_ns) = parts
        .x
        .par_iter_mut()
        .zip(parts.v.par_iter_mut())
        .zip(parts.c.par_iter_mut())
        .zip(parts.fe.par_iter_mut())
        .zip(parts.tau.par_iter_mut())
        .zip(parts.plastic.par_iter_mut())
        .with_min_len(256)
        .map(|(((((x, v), c), fe), tau), plastic)| {
            let r = (*x - p.origin_m) * inv_dx;
            let (bx, wx, fx) = weights(r.x);
            let (by, wy, fy) = weights(r.y);
            let (bz, wz, fz) = weights(r.z);
            let mut nv = DVec3::ZERO;
            let mut nc = DMat3::ZERO;
            for (k, wzk) in wz.iter().enumerate() {
                for (j, wyj) in wy.iter().enumerate() {
                    for (i, wxi) in wx.iter().enumerate() {
                        let w = wxi * wyj * wzk;
                        let node =
                            (bx as usize + i) + nx * ((by as usize + j) + ny * (bz as usize + k));
                        let gv = grid_v[node];
                        let dpos = DVec3::new(i as f64 - fx, j as f64 - fy, k as f64 - fz) * p.dx_m;
                        nv += gv * w;
                        nc += outer(gv, dpos) * (4.0 * inv_dx * inv_dx * w);
                    }
                }
            }
            *v = nv;
            *c = nc;
            *x += nv * dt;
            let t0 = Instant::now();
            let u = constitutive::update(material, (DMat3::IDENTITY + nc * dt) * *fe);
            let spent = t0.elapsed().as_nanos() as u64;
            *fe = u.fe;
            *tau = u.tau;
            *plastic += u.plastic_strain;
            (u.dissipation_jm3 * vol, spent)
        })
        .reduce(|| (0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    (
        dissipated,
        constitutive_ns as f64 * 1e-9 / rayon::current_num_threads() as f64,
    )
}
