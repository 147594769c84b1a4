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
use crate::math::EIGEN_LANES;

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
    // Transfers: velocity, affine field, position, trial F_E.
    parts
        .x
        .par_iter_mut()
        .zip(parts.v.par_iter_mut())
        .zip(parts.c.par_iter_mut())
        .zip(parts.fe.par_iter_mut())
        .with_min_len(256)
        .for_each(|(((x, v), c), fe)| {
            let r = (*x - p.origin_m) * inv_dx;
            let (bx, wx, fx) = weights(r.x);
            let (by, wy, fy) = weights(r.y);
            let (bz, wz, fz) = weights(r.z);
            // C = (4/dx²) Σ w v ⊗ (x_i − x_p) with x_i − x_p = dx (i − f): accumulate
            // Σ w v (i − f) column by column, each offset taken once per axis.
            let mut nv = DVec3::ZERO;
            let mut cols = [DVec3::ZERO; 3];
            for (k, wzk) in wz.iter().enumerate() {
                let dz = k as f64 - fz;
                for (j, wyj) in wy.iter().enumerate() {
                    let dy = j as f64 - fy;
                    let row = nx * ((by as usize + j) + ny * (bz as usize + k)) + bx as usize;
                    let wyz = wyj * wzk;
                    let mut sum_v = DVec3::ZERO;
                    let mut sum_vx = DVec3::ZERO;
                    for (i, wxi) in wx.iter().enumerate() {
                        let gv = grid_v[row + i] * wxi;
                        sum_v += gv;
                        sum_vx += gv * (i as f64 - fx);
                    }
                    nv += sum_v * wyz;
                    cols[0] += sum_vx * wyz;
                    cols[1] += sum_v * (wyz * dy);
                    cols[2] += sum_v * (wyz * dz);
                }
            }
            let nc = DMat3::from_cols(cols[0], cols[1], cols[2]) * (4.0 * inv_dx);
            *v = nv;
            *c = nc;
            *x += nv * dt;
            *fe = (DMat3::IDENTITY + nc * dt) * *fe;
        });
    // The constitutive update, timed as its own pass.
    let t0 = Instant::now();
    // EIGEN_LANES particles at a time (their eigen-solves side by side), the last few alone.
    const L: usize = EIGEN_LANES;
    let dissipated = parts
        .fe
        .par_chunks_mut(L)
        .zip(parts.tau.par_chunks_mut(L))
        .zip(parts.plastic.par_chunks_mut(L))
        .zip(parts.basis.par_chunks_mut(L))
        .with_min_len(64)
        .map(|(((fe, tau), plastic), basis)| {
            let mut dissipated = 0.0;
            let mut keep =
                |fe: &mut DMat3, tau: &mut DMat3, plastic: &mut f64, u: constitutive::Update| {
                    *fe = u.fe;
                    *tau = u.tau;
                    *plastic += u.plastic_strain;
                    dissipated += u.dissipation_jm3 * vol;
                };
            let trial: Result<[DMat3; L], _> = (&*fe).try_into();
            match (trial, <&mut [DMat3; L]>::try_from(&mut *basis)) {
                (Ok(f), Ok(b)) => constitutive::update_lanes(material, &f, b, |k, u| {
                    keep(&mut fe[k], &mut tau[k], &mut plastic[k], u)
                }),
                _ => {
                    for (k, b) in basis.iter_mut().enumerate() {
                        let u = constitutive::update_from(material, fe[k], b);
                        keep(&mut fe[k], &mut tau[k], &mut plastic[k], u);
                    }
                }
            }
            dissipated
        })
        .sum();
    (dissipated, t0.elapsed().as_secs_f64())
}
