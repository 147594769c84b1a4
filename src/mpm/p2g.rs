//! Particle to grid: mass and APIC momentum with the MLS-MPM stress force (Hu et al. 2018),
//!
//! ```text
//!   m_i += w_ip m_p,    (m v)_i += w_ip [m_p v_p + (m_p C_p − Δt V_p⁰ (4/dx²) τ_p)(x_i − x_p)]
//! ```
//!
//! **Parallel without data races**: particles are sorted (counting sort) into blocks of
//! 4×4×4 cells by their stencil's base node. A particle of a block writes only nodes of that
//! block's cells and the two node layers after them, so two blocks whose indices differ by 2
//! along some axis never write the same node. Blocks are coloured by the parity of their
//! three indices (8 colours); one colour's blocks run in parallel, colours one after the
//! other. The sum at a node is taken in a fixed order (colour, then block, then particle in
//! sorted order), so the result does not depend on the number of threads.

use glam::DVec3;
use rayon::prelude::*;

use super::{Solver, weights};

const BLOCK: i64 = 4;

/// Sorting buffers reused between steps.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    block_of: Vec<u32>,
    order: Vec<u32>,
    starts: Vec<u32>,
}

#[derive(Clone, Copy)]
struct Shared {
    mass: *mut f64,
    momentum: *mut DVec3,
}
// SAFETY: writes through these pointers go to disjoint node sets per concurrently processed
// block (module doc), and the arrays outlive the parallel section.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

pub fn particle_to_grid(s: &mut Solver) {
    let p = s.params;
    let nodes = p.nodes();
    let (nx, ny) = (nodes[0], nodes[1]);
    s.grid.mass.par_iter_mut().for_each(|m| *m = 0.0);
    s.grid
        .momentum
        .par_iter_mut()
        .for_each(|m| *m = DVec3::ZERO);
    let nb = p.cells.map(|c| (c as i64 / BLOCK + 1) as usize);
    let blocks = nb[0] * nb[1] * nb[2];
    let inv_dx = 1.0 / p.dx_m;
    let parts = &s.particles;
    let sc = &mut s.scratch;
    // Block of each particle.
    sc.block_of.resize(parts.len(), 0);
    sc.block_of
        .par_iter_mut()
        .zip(parts.x.par_iter())
        .for_each(|(b, x)| {
            let r = (*x - p.origin_m) * inv_dx;
            // Spelled out: `[0, 1, 2].map(..)` here was not inlined (1–2% of a step).
            let base = |x: f64| ((super::floor(x - 0.5) as i64).max(0) / BLOCK) as usize;
            *b = (base(r.x) + nb[0] * (base(r.y) + nb[1] * base(r.z))) as u32;
        });
    sc.starts.clear();
    sc.starts.resize(blocks + 1, 0);
    for &b in &sc.block_of {
        sc.starts[b as usize + 1] += 1;
    }
    for b in 0..blocks {
        sc.starts[b + 1] += sc.starts[b];
    }
    let mut fill = sc.starts.clone();
    sc.order.resize(parts.len(), 0);
    for (i, &b) in sc.block_of.iter().enumerate() {
        sc.order[fill[b as usize] as usize] = i as u32;
        fill[b as usize] += 1;
    }
    let shared = Shared {
        mass: s.grid.mass.as_mut_ptr(),
        momentum: s.grid.momentum.as_mut_ptr(),
    };
    let dt = s.dt;
    let stress_k = -dt * parts.volume_m3 * 4.0 * inv_dx * inv_dx;
    let m_p = parts.mass_kg;
    let (order, starts) = (&sc.order, &sc.starts);
    for colour in 0..8usize {
        let mine: Vec<usize> = (0..blocks)
            .filter(|&b| {
                let (bx, by, bz) = (b % nb[0], (b / nb[0]) % nb[1], b / (nb[0] * nb[1]));
                (bx & 1) | ((by & 1) << 1) | ((bz & 1) << 2) == colour
            })
            .filter(|&b| starts[b + 1] > starts[b])
            .collect();
        mine.par_iter().for_each(|&b| {
            let sh = shared;
            for &pi in &order[starts[b] as usize..starts[b + 1] as usize] {
                let i = pi as usize;
                let x = parts.x[i];
                let r = (x - p.origin_m) * inv_dx;
                let (bx, wx, fx) = weights(r.x);
                let (by, wy, fy) = weights(r.y);
                let (bz, wz, fz) = weights(r.z);
                let affine = (parts.c[i] * m_p + parts.tau[i] * stress_k) * p.dx_m;
                let mv = parts.v[i] * m_p;
                // (m v)_p + affine (x_i − x_p) with x_i − x_p = dx (a − fx, b − fy, c − fz):
                // each axis's term added once per stencil row.
                for (c, wzc) in wz.iter().enumerate() {
                    let along_z = mv + affine.z_axis * (c as f64 - fz);
                    for (b2, wyb) in wy.iter().enumerate() {
                        let along_y = along_z + affine.y_axis * (b2 as f64 - fy);
                        let wyz = wyb * wzc;
                        let row = nx * ((by as usize + b2) + ny * (bz as usize + c)) + bx as usize;
                        for (a, wxa) in wx.iter().enumerate() {
                            let w = wxa * wyz;
                            let node = row + a;
                            let value = along_y + affine.x_axis * (a as f64 - fx);
                            // SAFETY: see `Shared`; node < nodes (particles stay 2 cells
                            // inside the grid, checked every step).
                            unsafe {
                                *sh.mass.add(node) += w * m_p;
                                *sh.momentum.add(node) += value * w;
                            }
                        }
                    }
                }
            }
        });
    }
}
