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

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::{Node, Particles, Solver, Stencil};

const BLOCK: i64 = 4;

/// Sorting buffers reused between steps.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    block_of: Vec<u32>,
    order: Vec<u32>,
    starts: Vec<u32>,
}

#[derive(Clone, Copy)]
struct Shared(*mut Node);
// SAFETY: writes through this pointer go to disjoint node sets per concurrently processed
// block (module doc), and the array outlives the parallel section.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

/// What every particle's scatter needs.
#[derive(Clone, Copy)]
struct Consts {
    origin: DVec3,
    dx: f64,
    inv_dx: f64,
    stress_k: f64,
    m_p: f64,
    nx: usize,
    ny: usize,
}

pub fn particle_to_grid(s: &mut Solver) {
    let p = s.params;
    let nodes = p.nodes();
    s.grid
        .nodes
        .par_iter_mut()
        .with_min_len(4096)
        .for_each(|n| *n = Node::default());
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
    let shared = Shared(s.grid.nodes.as_mut_ptr());
    let k = Consts {
        origin: p.origin_m,
        dx: p.dx_m,
        inv_dx,
        stress_k: -s.dt * parts.volume_m3 * 4.0 * inv_dx * inv_dx,
        m_p: parts.mass_kg,
        nx: nodes[0],
        ny: nodes[1],
    };
    let avx2 = crate::math::has_avx2();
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
            let block = &order[starts[b] as usize..starts[b + 1] as usize];
            // SAFETY: see `Shared` (one block's nodes are written by this task only).
            unsafe { scatter(parts, block, k, shared, avx2) }
        });
    }
}

/// How many particles ahead [`scatter`] asks for a particle's state. A block's particles
/// lie in memory by creation order, so the state reads jump and the hardware prefetcher
/// does not follow them; without the hint, P2G waited on them (perf: 30% of its samples at
/// the loads of C and τ, which come from L3).
const PREFETCH_AHEAD: usize = 8;

/// Each particle of `block` in order, with its stencil, its affine momentum matrix
/// `(m_p C_p − Δt V_p⁰ (4/dx²) τ_p) dx` and its momentum `m_p v_p`, asking for the state of
/// the particle [`PREFETCH_AHEAD`] later meanwhile. Inlined into both builds of the scatter.
#[inline(always)]
fn for_each_particle(
    parts: &Particles,
    block: &[u32],
    k: Consts,
    mut scatter: impl FnMut(Stencil, DMat3, DVec3),
) {
    for (at, &pi) in block.iter().enumerate() {
        if let Some(&ahead) = block.get(at + PREFETCH_AHEAD) {
            prefetch(parts, ahead as usize);
        }
        let i = pi as usize;
        let st = Stencil::at(parts.x[i], k.origin, k.inv_dx);
        let affine = (parts.c[i] * k.m_p + parts.tau[i] * k.stress_k) * k.dx;
        scatter(st, affine, parts.v[i] * k.m_p);
    }
}

/// [`scatter_body`] in AVX2 registers, one node a register: the same products and sums in
/// the same order (no fused multiply-adds), so the same bits.
///
/// # Safety
/// The processor has AVX2; the rest as [`scatter`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn scatter_avx2(parts: &Particles, block: &[u32], k: Consts, grid: Shared) {
    use std::arch::x86_64::*;
    let quad = |v: DVec3, w: f64| _mm256_set_pd(w, v.z, v.y, v.x);
    for_each_particle(parts, block, k, |st, affine, mv| {
        let ([wx, wy, wz], [fx, fy, fz]) = (st.w, st.f);
        let (ax, ay, az) = (
            quad(affine.x_axis, 0.0),
            quad(affine.y_axis, 0.0),
            quad(affine.z_axis, 0.0),
        );
        let mv = quad(mv, k.m_p);
        let along_x = [0, 1, 2].map(|a| _mm256_mul_pd(ax, _mm256_set1_pd(a as f64 - fx)));
        for (c, wzc) in wz.iter().enumerate() {
            let along_z = _mm256_add_pd(mv, _mm256_mul_pd(az, _mm256_set1_pd(c as f64 - fz)));
            for (b, wyb) in wy.iter().enumerate() {
                let along_y =
                    _mm256_add_pd(along_z, _mm256_mul_pd(ay, _mm256_set1_pd(b as f64 - fy)));
                let wyz = wyb * wzc;
                let row = st.row(b, c, k.nx, k.ny);
                for (a, ax_a) in along_x.iter().enumerate() {
                    let w = _mm256_set1_pd(wx[a] * wyz);
                    let add = _mm256_mul_pd(_mm256_add_pd(along_y, *ax_a), w);
                    // SAFETY: the caller's (node < nodes); a Node is four f64 aligned to 32
                    // bytes.
                    unsafe {
                        let n = grid.0.add(row + a) as *mut f64;
                        _mm256_store_pd(n, _mm256_add_pd(_mm256_load_pd(n), add));
                    }
                }
            }
        }
    });
}

/// Ask for the cache lines of particle `i`'s state that P2G reads.
#[inline(always)]
fn prefetch(parts: &Particles, i: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        fn lines<T>(v: &[T], i: usize) {
            let start = v[i..].as_ptr() as *const i8;
            // SAFETY: a prefetch does not access memory; both addresses lie in `v[i]`.
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(start);
                _mm_prefetch::<_MM_HINT_T0>(start.add(size_of::<T>() - 1));
            }
        }
        lines(&parts.x, i);
        lines(&parts.v, i);
        lines(&parts.c, i);
        lines(&parts.tau, i);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (parts, i);
}

/// Scatter the particles `block` (indices into `parts`) to the grid, in their order.
///
/// # Safety
/// No other thread writes the nodes of this block's stencils meanwhile, and every
/// particle's stencil lies on the grid.
unsafe fn scatter(parts: &Particles, block: &[u32], k: Consts, grid: Shared, avx2: bool) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the processor has AVX2; the rest is the caller's.
        return unsafe { scatter_avx2(parts, block, k, grid) };
    }
    let _ = avx2;
    // SAFETY: the caller's.
    unsafe { scatter_body(parts, block, k, grid) }
}

/// [`scatter`]'s loop without AVX2. The node sums are the products and sums of the 3-vector
/// form in its order, lane 3 carrying the mass (its affine entries are zero).
#[inline(always)]
unsafe fn scatter_body(parts: &Particles, block: &[u32], k: Consts, grid: Shared) {
    for_each_particle(parts, block, k, |st, affine, mv| {
        let ([wx, wy, wz], [fx, fy, fz]) = (st.w, st.f);
        let (ax, ay, az) = (
            Node::new(affine.x_axis, 0.0),
            Node::new(affine.y_axis, 0.0),
            Node::new(affine.z_axis, 0.0),
        );
        // (m v, m)_p + affine (x_i − x_p) with x_i − x_p = dx (a − fx, b − fy, c − fz):
        // each axis's term once per stencil row, the x terms once per particle.
        let mv = Node::new(mv, k.m_p);
        let along_x = [0, 1, 2].map(|a| ax.scale(a as f64 - fx));
        for (c, wzc) in wz.iter().enumerate() {
            let along_z = mv.add(az.scale(c as f64 - fz));
            for (b, wyb) in wy.iter().enumerate() {
                let along_y = along_z.add(ay.scale(b as f64 - fy));
                let wyz = wyb * wzc;
                let row = st.row(b, c, k.nx, k.ny);
                for a in 0..3 {
                    let w = wx[a] * wyz;
                    // SAFETY: the caller's (node < nodes).
                    unsafe {
                        let n = grid.0.add(row + a);
                        *n = (*n).add(along_y.add(along_x[a]).scale(w));
                    }
                }
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The AVX2 scatter and the plain one give the same grid, bit for bit (CI's machines
    /// have AVX2, so the solver's tests run only the first).
    #[test]
    fn the_avx2_scatter_is_the_plain_one() {
        if !crate::math::has_avx2() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (n, dx) = (12usize, 0.1);
        let mut x = |lo: f64| rng.random_range(lo..(n as f64 - 2.0) * dx);
        let positions: Vec<DVec3> = (0..500)
            .map(|_| DVec3::new(x(2.0 * dx), x(2.0 * dx), x(2.0 * dx)))
            .collect();
        let mut parts = Particles::at_rest(positions, 1e-4, 1600.0);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut m =
            |s: f64| DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-s..s)));
        for i in 0..parts.len() {
            parts.c[i] = m(3.0);
            parts.tau[i] = m(1e4);
            parts.v[i] = m(1.0).x_axis;
        }
        let k = Consts {
            origin: DVec3::ZERO,
            dx,
            inv_dx: 1.0 / dx,
            stress_k: -1e-4 * 1e-4 * 4.0 / (dx * dx),
            m_p: parts.mass_kg,
            nx: n + 1,
            ny: n + 1,
        };
        let order: Vec<u32> = (0..parts.len() as u32).collect();
        let [wide, plain] = [true, false].map(|avx2| {
            let mut g = vec![Node::default(); (n + 1).pow(3)];
            // SAFETY: one thread; every stencil is on the grid (particles 2 cells inside).
            unsafe { scatter(&parts, &order, k, Shared(g.as_mut_ptr()), avx2) };
            g
        });
        assert!(plain.iter().any(|n| n.mass() > 0.0));
        for (a, b) in wide.iter().zip(&plain) {
            assert_eq!(a.0.map(f64::to_bits), b.0.map(f64::to_bits));
        }
    }
}
