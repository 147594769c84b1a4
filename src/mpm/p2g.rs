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
//!
//! The blocks come from the last G2P, which keys each particle by the position it moves it
//! to ([`Keys`]); only before the first step are they worked out here. The race freedom does
//! not rest on them: each particle's stencil is checked against its block before it is
//! scattered, and a particle found outside (the positions were changed between steps) sends
//! P2G back to key and sort every particle afresh.
//!
//! Only the tiles of 4×4×4 nodes the blocks' stencils reach are cleared (the next step) and
//! updated ([`Scratch::for_each_written_node`]); the rest of the grid stays zero. Clearing and
//! updating every node cost 7% of a step with the column collapse on a 64³ grid.

use glam::{DMat3, DVec3, Mat3};
use rayon::prelude::*;

use super::{Node, Particles, Solver, Stencil};

const BLOCK: i64 = 4;
/// Cells in a block.
const CELLS: usize = (BLOCK * BLOCK * BLOCK) as usize;
const _: () = assert!(BLOCK == 4, "Keys::fill divides by BLOCK as a shift by 2");

/// Sorting buffers reused between steps.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// Each particle's block ([`Keys`]).
    block_of: Vec<u32>,
    /// Whether the last G2P wrote `block_of` for the positions it moved the particles to
    /// ([`Scratch::fresh_block_keys`]), so P2G need not read the positions once more (that
    /// pass was 3–5% of a step). P2G checks every particle against its block all the same.
    keys_fresh: bool,
    order: Vec<u32>,
    starts: Vec<u32>,
    /// The tiles of 4×4×4 nodes the last P2G wrote, by tile coordinates (those of the block
    /// whose cells the tile's nodes start: a block's particles write its tile and the next
    /// along each axis); every other node of the grid is zero. The grid update and the next
    /// P2G's clearing visit only these.
    tiles: Vec<[usize; 3]>,
    /// The blocks with particles, by colour (module doc), and which tiles are in `tiles`:
    /// worked out in one pass over the blocks ([`Scratch::find_tiles`]). Listed colour by
    /// colour in the scatter and tested tile by tile against each tile's eight blocks, the
    /// blocks took nine serial passes a step, 2–4% of P2G.
    by_colour: [Vec<u32>; 8],
    listed: Vec<bool>,
    /// Spare buffers for [`Scratch::reorder`], one a type, swapped with the particles'.
    spare: Spare,
}

#[derive(Debug, Clone, Default)]
struct Spare {
    vec3: Vec<DVec3>,
    mat3: Vec<DMat3>,
    mat3_f32: Vec<Mat3>,
    f64: Vec<f64>,
    u32: Vec<u32>,
}

impl Scratch {
    /// The block keys of `n` particles, for G2P to write from their new positions
    /// ([`Keys::key`]); the next P2G sorts by them.
    pub(super) fn fresh_block_keys(&mut self, n: usize) -> &mut [u32] {
        self.block_of.resize(n, 0);
        self.keys_fresh = true;
        &mut self.block_of
    }

    /// `tiles`: those written by the particles of the blocks in `starts` (a block's
    /// stencils reach the nodes of its tile and of the next tile along each axis), and
    /// `by_colour`, those blocks by colour.
    fn find_tiles(&mut self, keys: &Keys) {
        let nb = keys.nb;
        self.listed.clear();
        self.listed.resize(keys.blocks(), false);
        self.tiles.clear();
        self.by_colour.iter_mut().for_each(Vec::clear);
        for b in 0..keys.blocks() {
            if self.starts[b + 1] == self.starts[b] {
                continue;
            }
            let [bx, by, bz] = keys.coords(b);
            self.by_colour[(bx & 1) | ((by & 1) << 1) | ((bz & 1) << 2)].push(b as u32);
            for d in 0..8 {
                let t = [bx + (d & 1), by + ((d >> 1) & 1), bz + (d >> 2)];
                if t[0] < nb[0] && t[1] < nb[1] && t[2] < nb[2] {
                    let listed = &mut self.listed[keys.index(t) as usize];
                    if !std::mem::replace(listed, true) {
                        self.tiles.push(t);
                    }
                }
            }
        }
        if rayon::current_num_threads() > 1 {
            // Largest first, so that the threads finish a colour together (the scatter takes
            // the blocks one by one, [`scatter_blocks`]). Alone, a thread keeps the blocks in
            // space order, whose nodes and particles lie closer in memory.
            let starts = &self.starts;
            let size = |b: &u32| starts[*b as usize + 1] - starts[*b as usize];
            for blocks in &mut self.by_colour {
                blocks.sort_by_key(|b| std::cmp::Reverse(size(b)));
            }
        }
    }

    /// `f` on each node (with its grid coordinates) of the tiles the last P2G wrote, tiles in
    /// parallel; all other nodes of `grid` (`nodes` across) are zero.
    pub(super) fn for_each_written_node(
        &self,
        grid: &mut [Node],
        nodes: [usize; 3],
        f: impl Fn([usize; 3], &mut Node) + Sync,
    ) {
        assert_eq!(grid.len(), nodes[0] * nodes[1] * nodes[2]);
        let shared = Shared(grid.as_mut_ptr());
        let tiles = &self.tiles;
        (0..tiles.len())
            .into_par_iter()
            .with_min_len(8)
            .for_each(|t| {
                let tile = tiles[t];
                if let Some(&next) = tiles.get(t + 1) {
                    let corner = next.map(|c| BLOCK as usize * c);
                    prefetch_nodes(shared.0, corner, BLOCK as usize, nodes);
                }
                let corner = tile.map(|c| BLOCK as usize * c);
                let end = |a: usize| (corner[a] + BLOCK as usize).min(nodes[a]);
                for k in corner[2]..end(2) {
                    for j in corner[1]..end(1) {
                        for i in corner[0]..end(0) {
                            let n = i + nodes[0] * (j + nodes[1] * k);
                            // SAFETY: i, j, k are within `nodes`, so n < grid.len() (asserted);
                            // the tiles are distinct (`find_tiles`), so no other task has node n.
                            f([i, j, k], unsafe { &mut *shared.at(n) });
                        }
                    }
                }
            });
    }

    /// Put the particles (and their block keys) in memory by the block of their present
    /// positions (G2P's keys) and, within a block, by the cell of their stencil base
    /// ([`Keys::cell`]), so that a block's particles are next to each other and those of a
    /// cell too. Both sorts are stable: particles of a cell keep their order, and the sums
    /// at a node change order (and round differently) only where particles have changed cell
    /// since, as does the dissipation's sum.
    ///
    /// In creation order a block's particles lie scattered through memory, so P2G reads each
    /// particle's state from cache lines of its own (perf put an eighth of the scatter's
    /// samples on the prefetches of that state). Reordered every 16 steps, P2G took about
    /// 10% less time, the copies counted (64³ bench column, 1 thread). By cell within the
    /// block as well (in creation order, neighbours along x alternate between two bases),
    /// the step ran 1.06x faster at 1 thread and 1.12x at 2 (8 interleaved rounds each).
    pub(super) fn reorder(&mut self, parts: &mut Particles, keys: &Keys) {
        if self.order.len() != parts.len() || self.block_of.len() != parts.len() {
            return;
        }
        // By the blocks of the present positions (G2P's keys), each block's particles by
        // the cell of their stencil's base (`Keys::cell`).
        self.sort(keys.blocks());
        self.by_cell(&parts.x, keys);
        fn permute<T: Copy + Send + Sync>(v: &mut Vec<T>, spare: &mut Vec<T>, order: &[u32]) {
            spare.clear();
            spare.par_extend(order.par_iter().map(|&i| v[i as usize]));
            std::mem::swap(v, spare);
        }
        let (o, sp) = (&self.order[..], &mut self.spare);
        permute(&mut parts.x, &mut sp.vec3, o);
        permute(&mut parts.v, &mut sp.vec3, o);
        permute(&mut parts.c, &mut sp.mat3, o);
        permute(&mut parts.fe, &mut sp.mat3, o);
        permute(&mut parts.tau, &mut sp.mat3_f32, o);
        permute(&mut parts.basis, &mut sp.mat3, o);
        permute(&mut parts.plastic, &mut sp.f64, o);
        permute(&mut parts.id, &mut sp.u32, o);
        permute(&mut self.block_of, &mut sp.u32, o);
        // The keys are the particles' own, reordered with them; the sort is now the identity.
        for (k, i) in self.order.iter_mut().enumerate() {
            *i = k as u32;
        }
    }

    /// Each block's run of `order` sorted by the cell of the particles' stencil bases in
    /// the block (`Keys::cell`; a counting sort, stable).
    fn by_cell(&mut self, x: &[DVec3], keys: &Keys) {
        let mut runs = Vec::with_capacity(self.starts.len());
        let mut rest = &mut self.order[..];
        for w in self.starts.windows(2) {
            let (run, after) = rest.split_at_mut((w[1] - w[0]) as usize);
            if run.len() > 1 {
                runs.push(run);
            }
            rest = after;
        }
        runs.par_iter_mut().for_each_init(
            <(Vec<u32>, Vec<u32>)>::default,
            |(cells, sorted), run| {
                let mut count = [0u32; CELLS + 1];
                cells.clear();
                cells.extend(run.iter().map(|&i| keys.cell(x[i as usize])));
                for &c in cells.iter() {
                    count[c as usize + 1] += 1;
                }
                for c in 0..CELLS {
                    count[c + 1] += count[c];
                }
                sorted.clear();
                sorted.resize(run.len(), 0);
                for (&i, &c) in run.iter().zip(cells.iter()) {
                    let at = &mut count[c as usize];
                    sorted[*at as usize] = i;
                    *at += 1;
                }
                run.copy_from_slice(sorted);
            },
        );
    }

    /// `order`: the particles sorted by block (counting sort, stable), `starts`: where each
    /// of the `blocks` begins in it.
    ///
    /// By runs of particles of one block: the particles lie in memory mostly by block
    /// ([`Scratch::reorder`]), and counted or placed one by one, each particle's count
    /// waited on the last one's store to the same counter (the sort was serial time of
    /// about 5 ns a particle, 15% of P2G at 2 threads). And in parts side by side, one a
    /// thread: each counts its particles by block, then places them after those of the
    /// parts before it, so the order is the serial sort's.
    fn sort(&mut self, blocks: usize) {
        let n = self.block_of.len();
        let parts = match n >= 1 << 16 {
            true => rayon::current_num_threads(),
            false => 1,
        };
        let chunk = n.div_ceil(parts).max(1);
        /// The runs of one block in `keys`: (block, length).
        fn runs(keys: &[u32]) -> impl Iterator<Item = (usize, u32)> + '_ {
            keys.chunk_by(|a, b| a == b)
                .map(|r| (r[0] as usize, r.len() as u32))
        }
        // Each part's count by block, then where its particles of each block go.
        let mut fill: Vec<Vec<u32>> = (self.block_of.par_chunks(chunk))
            .map(|keys| {
                let mut count = vec![0u32; blocks];
                for (b, len) in runs(keys) {
                    count[b] += len;
                }
                count
            })
            .collect();
        self.starts.clear();
        self.starts.resize(blocks + 1, 0);
        for b in 0..blocks {
            let mut at = self.starts[b];
            for fill in &mut fill {
                (fill[b], at) = (at, at + fill[b]);
            }
            self.starts[b + 1] = at;
        }
        self.order.resize(n, 0);
        let order = Shared(self.order.as_mut_ptr());
        (self.block_of.par_chunks(chunk))
            .zip(fill.par_iter_mut())
            .enumerate()
            .for_each(|(part, (keys, fill))| {
                let mut i = (part * chunk) as u32;
                for (b, len) in runs(keys) {
                    let at = &mut fill[b];
                    for k in 0..len {
                        // SAFETY: part `part`'s particles of block b go to
                        // `fill[b]..fill[b] + count`, within `order` (the counts add up to
                        // n) and apart from every other part's and block's.
                        unsafe { *order.at((*at + k) as usize) = i + k };
                    }
                    (*at, i) = (*at + len, i + len);
                }
            });
    }
}

/// Ask for the cache lines of the grid's nodes from `corner` (grid coordinates), `span`
/// along each axis (cut at the grid's end): each row of `span` nodes from its first line,
/// a line at a time. The rows lie a grid row apart, and the visits that call this jump
/// from one region to the next, where the hardware's prefetch does not follow: the grid
/// update and the clearing ask for the next tile's nodes (the grid update took 1.42x as
/// long without), the scatter for the next block's (P2G 1.05x).
#[inline(always)]
fn prefetch_nodes(grid: *const Node, corner: [usize; 3], span: usize, nodes: [usize; 3]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let end = |a: usize| (corner[a] + span).min(nodes[a]);
        for k in corner[2]..end(2) {
            for j in corner[1]..end(1) {
                let at = grid.wrapping_add(corner[0] + nodes[0] * (j + nodes[1] * k)) as *const i8;
                for line in (0..span * size_of::<Node>()).step_by(64) {
                    // SAFETY: a prefetch does not access memory.
                    unsafe { _mm_prefetch::<_MM_HINT_T0>(at.wrapping_add(line)) };
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (grid, corner, span, nodes);
}

/// Which block a position's stencil falls in: its base node `floor(r − ½)` per axis
/// (negatives as 0) over [`BLOCK`], clamped to the last block (a particle past the grid is
/// then stopped by its stencil check, [`for_each_particle`]); blocks x fastest.
#[derive(Debug, Clone, Copy)]
pub(super) struct Keys {
    origin: DVec3,
    inv_dx: f64,
    /// Blocks along each axis.
    nb: [usize; 3],
}

impl Keys {
    pub(super) fn new(p: &super::Params) -> Self {
        Self {
            origin: p.origin_m,
            inv_dx: 1.0 / p.dx_m,
            nb: p.cells.map(|c| (c as i64 / BLOCK + 1) as usize),
        }
    }

    fn blocks(&self) -> usize {
        self.nb[0] * self.nb[1] * self.nb[2]
    }

    /// Ask for the nodes the stencils of block `b`'s particles read ([`prefetch_nodes`]).
    #[inline(always)]
    pub(super) fn prefetch_block(&self, grid: *const Node, b: u32, nodes: [usize; 3]) {
        let corner = self.coords(b as usize).map(|c| BLOCK as usize * c);
        prefetch_nodes(grid, corner, BLOCK as usize + 2, nodes);
    }

    /// Block coordinates of block `b`.
    fn coords(&self, b: usize) -> [usize; 3] {
        let nb = self.nb;
        [b % nb[0], (b / nb[0]) % nb[1], b / (nb[0] * nb[1])]
    }

    #[inline(always)]
    fn index(&self, b: [usize; 3]) -> u32 {
        let nb = self.nb;
        let at = |k: usize| b[k].min(nb[k] - 1);
        (at(0) + nb[0] * (at(1) + nb[1] * at(2))) as u32
    }

    /// The stencil base of position `x` along each axis, negatives as 0.
    #[inline(always)]
    fn base(&self, x: DVec3) -> [i64; 3] {
        let r = (x - self.origin) * self.inv_dx;
        // Spelled out: `[0, 1, 2].map(..)` here was not inlined (1–2% of a step).
        let at = |x: f64| (super::floor(x - 0.5) as i64).max(0);
        [at(r.x), at(r.y), at(r.z)]
    }

    /// The cell of position `x`'s stencil base in its block (x fastest, `0..CELLS`).
    #[inline(always)]
    fn cell(&self, x: DVec3) -> u32 {
        let [bx, by, bz] = self.base(x).map(|b| (b % BLOCK) as u32);
        bx + BLOCK as u32 * (by + BLOCK as u32 * bz)
    }

    /// The block of position `x`.
    #[inline(always)]
    pub(super) fn key(&self, x: DVec3) -> u32 {
        let [bx, by, bz] = self.base(x);
        self.index([bx, by, bz].map(|b| (b / BLOCK) as usize))
    }

    /// [`Keys::key`] with the three axes side by side in one AVX2 register (the scalar
    /// form's saturating conversions cost 5% of a step). The same key: the floors are exact
    /// and `max` gives its second operand, 0, for a NaN base as the scalar conversion does.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn key_avx2(&self, x: DVec3) -> u32 {
        use std::arch::x86_64::*;
        let (_, base) = super::base_avx2(x, self.origin, self.inv_dx);
        let base = _mm256_max_pd(base, _mm256_setzero_pd());
        let q = _mm_srli_epi32::<2>(_mm256_cvttpd_epi32(base));
        let at = |k: i32| k as u32 as usize;
        self.index([
            at(_mm_extract_epi32::<0>(q)),
            at(_mm_extract_epi32::<1>(q)),
            at(_mm_extract_epi32::<2>(q)),
        ])
    }

    /// [`Keys::key_avx2`] of four positions given by axis (lane l of `x[a]`: axis a of
    /// position l): the same operations lane by lane (the index's sums and products in
    /// u32, where its values fit), so the same keys.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn key4_avx2(&self, x: [std::arch::x86_64::__m256d; 3]) -> [u32; 4] {
        use std::arch::x86_64::*;
        let nb = self.nb.map(|n| _mm_set1_epi32(n as i32));
        let one = _mm_set1_epi32(1);
        let inv_dx = _mm256_set1_pd(self.inv_dx);
        let at = |a: usize| {
            let (_, base) = super::coords_avx2(x[a], _mm256_set1_pd(self.origin[a]), inv_dx);
            let base = _mm256_max_pd(base, _mm256_setzero_pd());
            let q = _mm_srli_epi32::<2>(_mm256_cvttpd_epi32(base));
            _mm_min_epu32(q, _mm_sub_epi32(nb[a], one))
        };
        let (bx, by, bz) = (at(0), at(1), at(2));
        let index = _mm_add_epi32(
            bx,
            _mm_mullo_epi32(nb[0], _mm_add_epi32(by, _mm_mullo_epi32(nb[1], bz))),
        );
        let mut out = [0u32; 4];
        // SAFETY: `out` holds four u32 (an unaligned store).
        unsafe { _mm_storeu_si128(out.as_mut_ptr() as *mut __m128i, index) };
        out
    }

    /// The block of each position `x`, into `out`.
    fn fill(&self, x: &[DVec3], out: &mut [u32], avx2: bool) {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            #[target_feature(enable = "avx2")]
            fn wide(keys: &Keys, x: &[DVec3], out: &mut [u32]) {
                for (b, x) in out.iter_mut().zip(x) {
                    *b = keys.key_avx2(*x);
                }
            }
            // SAFETY: the processor has AVX2.
            return unsafe { wide(self, x, out) };
        }
        let _ = avx2;
        for (b, x) in out.iter_mut().zip(x) {
            *b = self.key(*x);
        }
    }
}

/// An array that parallel tasks write in disjoint places: the grid's nodes (a block's in
/// the scatter, module doc; a tile's in [`Scratch::for_each_written_node`]) and the sort's
/// order (a part's places, [`Scratch::sort`]).
struct Shared<T>(*mut T);
impl<T> Clone for Shared<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Shared<T> {}
// SAFETY: writes through this pointer go to disjoint places per task (above), and the array
// outlives the parallel section.
unsafe impl<T> Send for Shared<T> {}
unsafe impl<T> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// Where element `n` is (a method, so that closures take the whole `Shared`).
    fn at(self, n: usize) -> *mut T {
        self.0.wrapping_add(n)
    }
}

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
    nz: usize,
}

impl Consts {
    /// For the particles `parts` on the grid `p`, with time step `dt`.
    fn new(p: &super::Params, dt: f64, parts: &Particles) -> Self {
        let inv_dx = 1.0 / p.dx_m;
        let [nx, ny, nz] = p.nodes();
        Self {
            origin: p.origin_m,
            dx: p.dx_m,
            inv_dx,
            stress_k: -dt * parts.volume_m3 * 4.0 * inv_dx * inv_dx,
            m_p: parts.mass_kg,
            nx,
            ny,
            nz,
        }
    }
}

pub fn particle_to_grid(s: &mut Solver) {
    let p = s.params;
    let keys = Keys::new(&p);
    let parts = &s.particles;
    let sc = &mut s.scratch;
    let avx2 = crate::math::has_avx2();
    let wide = crate::math::has_avx2_fma();
    let k = Consts::new(&p, s.dt, parts);
    let fill = |sc: &mut Scratch| {
        sc.block_of.resize(parts.len(), 0);
        sc.block_of
            .par_chunks_mut(4096)
            .zip(parts.x.par_chunks(4096))
            .for_each(|(b, x)| keys.fill(x, b, avx2));
    };
    let mut keyed_here = !(std::mem::take(&mut sc.keys_fresh) && sc.block_of.len() == parts.len());
    if keyed_here {
        fill(sc);
    }
    let grid = &mut s.grid.nodes;
    let nodes = p.nodes();
    loop {
        // The nodes written since the last clearing back to zero (the only ones that are not).
        sc.for_each_written_node(grid, nodes, |_, n| *n = Node::default());
        sc.sort(keys.blocks());
        sc.find_tiles(&keys);
        if scatter_blocks(parts, sc, keys, k, grid, wide) {
            return;
        }
        assert!(
            !keyed_here,
            "fresh block keys put a particle outside its block"
        );
        // The positions changed since G2P wrote the keys: key and sort them afresh.
        fill(sc);
        keyed_here = true;
    }
}

/// Scatter the particles to the (cleared) `grid`, block by block in colours (module doc), in
/// the order of `sc`; false, the grid unfinished (written only in `sc`'s tiles), if a
/// particle is not in the block it was sorted into.
fn scatter_blocks(
    parts: &Particles,
    sc: &Scratch,
    keys: Keys,
    k: Consts,
    grid: &mut [Node],
    wide: bool,
) -> bool {
    assert_eq!(grid.len(), k.nx * k.ny * k.nz);
    let shared = Shared(grid.as_mut_ptr());
    let (order, starts) = (&sc.order, &sc.starts);
    // Block `at` of a colour's list, asking first for the nodes of the next (which the
    // same thread takes next, mostly: in order alone, by halves in parallel).
    let one = |mine: &[u32], at: usize| {
        if let Some(&next) = mine.get(at + 1) {
            keys.prefetch_block(shared.0, next, [k.nx, k.ny, k.nz]);
        }
        let b = mine[at] as usize;
        let block = &order[starts[b] as usize..starts[b + 1] as usize];
        // SAFETY: the grid has k's nodes (asserted); one block's nodes are written by this
        // task only (`Shared`: `scatter` stops at a particle not in the block).
        unsafe { scatter(parts, block, keys.coords(b), k, shared, wide) }
    };
    // In parallel, a block a task (the colours' blocks differ in size, up to 512 particles;
    // split in runs, the threads waited on each other at each colour's end: P2G took 7%
    // longer at 2 threads). Alone, without the pool's splitting (2% of P2G at 1 thread).
    let parallel = rayon::current_num_threads() > 1;
    sc.by_colour.iter().all(|mine| match parallel {
        true => (0..mine.len())
            .into_par_iter()
            .with_max_len(1)
            .all(|at| one(mine, at)),
        false => (0..mine.len()).all(|at| one(mine, at)),
    })
}

/// How many particles ahead [`scatter`] asks for a particle's state. A block's particles
/// lie in memory by creation order, so the state reads jump and the hardware prefetcher
/// does not follow them; without the hint, P2G waited on them (perf: 30% of its samples at
/// the loads of C and τ, which come from L3).
const PREFETCH_AHEAD: usize = 8;

/// Each particle of `block` in order, with its stencil (from `stencil`), its affine momentum
/// matrix `(m_p C_p − Δt V_p⁰ (4/dx²) τ_p) dx` and its momentum `m_p v_p`, asking for the
/// state of the particle [`PREFETCH_AHEAD`] later meanwhile; false, at the first particle
/// whose stencil base is not in the block at block coordinates `home` (the rest not given).
/// Inlined into both builds of the scatter.
///
/// # Panics
/// If a particle's stencil is off the grid (the solver stops a step before that; this keeps
/// the unchecked node writes in bounds whatever the caller did with the particles).
#[inline(always)]
fn for_each_particle(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    stencil: impl Fn(DVec3) -> Stencil,
    mut scatter: impl FnMut(Stencil, usize),
) -> bool {
    let b = BLOCK as usize;
    // One length for the state P2G reads, so that the check of x[i] covers the others.
    let n = parts.x.len();
    assert!(parts.v.len() == n && parts.c.len() == n && parts.tau.len() == n);
    for (at, &pi) in block.iter().enumerate() {
        if let Some(&ahead) = block.get(at + PREFETCH_AHEAD) {
            prefetch(parts, ahead as usize);
        }
        let i = pi as usize;
        let st = stencil(parts.x[i]);
        assert!(
            st.on([k.nx, k.ny, k.nz]),
            "particle {i} at {} m: its stencil is off the grid",
            parts.x[i]
        );
        let [hx, hy, hz] = home;
        if st.base[0] / b != hx || st.base[1] / b != hy || st.base[2] / b != hz {
            return false;
        }
        scatter(st, i);
    }
    true
}

/// Particle i's affine matrix `(m_p C + stress_k τ) dx` (the scatter's, per entry).
#[inline(always)]
fn affine_of(parts: &Particles, i: usize, k: &Consts) -> DMat3 {
    (parts.c[i] * k.m_p + parts.tau[i].as_dmat3() * k.stress_k) * k.dx
}

/// [`scatter_body`] in AVX2 registers, one node a register: the same products, sums and
/// fused multiply-adds in the same order, so the same bits. Built twice (the same source,
/// from [`scatter_wide!`]): [`scatter_avx2`], and [`scatter_avx512`] with AVX-512VL's 32
/// vector registers, where the processor has them (`crate::math::has_avx512vl`), which keep
/// the stencil's lanes out of the stack (26 stack accesses against 74): P2G 1.04–1.07x.
///
/// # Safety
/// The processor has the build's features; the rest as [`scatter`].
macro_rules! scatter_wide {
    ($name:ident, $features:literal) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $name(
            parts: &Particles,
            block: &[u32],
            home: [usize; 3],
            k: Consts,
            grid: Shared<Node>,
        ) -> bool {
            use std::arch::x86_64::*;
            let quad = |v: DVec3, w: f64| _mm256_set_pd(w, v.z, v.y, v.x);
            let stencil = |x: DVec3| Stencil::at_avx2(x, k.origin, k.inv_dx);
            let three = _mm256_setr_epi64x(-1, -1, -1, 0);
            let three_f32 = _mm_setr_epi32(-1, -1, -1, 0);
            let (mul, add, set, fma) = (
                _mm256_mul_pd,
                _mm256_add_pd,
                _mm256_set1_pd,
                _mm256_fmadd_pd,
            );
            let (m_p, stress_k, dx) = (set(k.m_p), set(k.stress_k), set(k.dx));
            for_each_particle(parts, block, home, k, stencil, |st, i| {
                let ([wx, wy, wz], [fx, fy, fz]) = (st.w, st.f);
                // `affine_of` column by column in registers, lane 3 zero (the same products).
                let (cp, tp) = (
                    parts.c[i..].as_ptr() as *const f64,
                    parts.tau[i..].as_ptr() as *const f32,
                );
                // SAFETY: column j is the three f64 (f32 for τ) from 3j of a DMat3 (Mat3),
                // nine of them; the mask keeps the fourth lane of each load off. τ's f32 to
                // f64 is exact.
                let column = |j: usize| unsafe {
                    let c = _mm256_maskload_pd(cp.add(3 * j), three);
                    let t = _mm256_cvtps_pd(_mm_maskload_ps(tp.add(3 * j), three_f32));
                    mul(add(mul(c, m_p), mul(t, stress_k)), dx)
                };
                let (ax, ay, az) = (column(0), column(1), column(2));
                let mv = quad(parts.v[i] * k.m_p, k.m_p);
                let wxv = wx.map(|w| set(w));
                let along_x: [__m256d; 3] =
                    std::array::from_fn(|a| mul(ax, set(wx[a] * (a as f64 - fx))));
                let first = st.row(0, 0, k.nx, k.ny);
                for (c, wzc) in wz.iter().enumerate() {
                    let along_z = fma(az, set(c as f64 - fz), mv);
                    for (b, wyb) in wy.iter().enumerate() {
                        let along_y = fma(ay, set(b as f64 - fy), along_z);
                        let wyz = set(wyb * wzc);
                        let row = first + b * k.nx + c * k.nx * k.ny;
                        for a in 0..3 {
                            let x = fma(along_y, wxv[a], along_x[a]);
                            // SAFETY: the stencil is on the grid (checked) and in the block the
                            // caller gave this thread (row + a is its node (a, b, c)); a Node is
                            // four f64 aligned to 32 bytes.
                            unsafe {
                                let n = grid.0.add(row + a) as *mut f64;
                                _mm256_store_pd(n, fma(x, wyz, _mm256_load_pd(n)));
                            }
                        }
                    }
                }
            })
        }
    };
}
scatter_wide!(scatter_avx2, "avx2,fma");
scatter_wide!(scatter_avx512, "avx2,fma,avx512f,avx512vl");

/// Ask for the cache lines of particle `i`'s state that P2G reads.
#[inline(always)]
fn prefetch(parts: &Particles, i: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        fn lines<T>(v: &[T], i: usize) {
            // Not bounds-checked (four checks a particle): a prefetch does not access
            // memory, so an address past `v` would be harmless.
            let start = v.as_ptr().wrapping_add(i) as *const i8;
            // SAFETY: a prefetch does not access memory.
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(start);
                _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(size_of::<T>() - 1));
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

/// Scatter the particles `block` (indices into `parts`) to the grid, in their order, if
/// they are all in the block at block coordinates `home`; false, stopping at the first that
/// is not ([`for_each_particle`]). `wide`: the processor has AVX2 and FMA
/// (`crate::math::has_avx2_fma`).
///
/// # Safety
/// `grid` points to `k.nx × k.ny × k.nz` nodes, and no other thread writes the nodes of the
/// block at `home` (its cells and the two node layers after them) meanwhile. (A stencil off
/// the grid panics.)
unsafe fn scatter(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    grid: Shared<Node>,
    wide: bool,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if wide {
        if crate::math::has_avx512vl() {
            // SAFETY: the processor has AVX2 and FMA (`wide`) and AVX-512F/VL; the rest is
            // the caller's.
            return unsafe { scatter_avx512(parts, block, home, k, grid) };
        }
        // SAFETY: the processor has AVX2 and FMA (`wide`); the rest is the caller's.
        return unsafe { scatter_avx2(parts, block, home, k, grid) };
    }
    let _ = wide;
    // SAFETY: the caller's.
    unsafe { scatter_body(parts, block, home, k, grid) }
}

/// [`scatter`]'s loop without AVX2: to node (a, b, c) of the stencil,
/// `w_b w_c (w_a (m v, m)_p + A d)` with A the affine matrix (lane 3, the mass's, zero) and
/// `d = x_i − x_p` in cells, as
///
/// ```text
///   along_y = (m v, m) + A_z d_c + A_y d_b   (once per stencil row)
///   node   += w_b w_c (w_a along_y + A_x (w_a d_a))
/// ```
///
/// in fused multiply-adds, `A_x (w_a d_a)` once per particle: three instructions a node in
/// the AVX2 build (against six as products and sums).
#[inline(always)]
unsafe fn scatter_body(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    grid: Shared<Node>,
) -> bool {
    let stencil = |x: DVec3| Stencil::at(x, k.origin, k.inv_dx);
    let lanes = |v: DVec3, w: f64| [v.x, v.y, v.z, w];
    for_each_particle(parts, block, home, k, stencil, |st, i| {
        let affine = affine_of(parts, i, &k);
        let ([wx, wy, wz], [fx, fy, fz]) = (st.w, st.f);
        let (ax, ay, az) = (
            lanes(affine.x_axis, 0.0),
            lanes(affine.y_axis, 0.0),
            lanes(affine.z_axis, 0.0),
        );
        let mv = lanes(parts.v[i] * k.m_p, k.m_p);
        let along_x: [[f64; 4]; 3] = std::array::from_fn(|a| {
            let s = wx[a] * (a as f64 - fx);
            ax.map(|x| x * s)
        });
        for (c, wzc) in wz.iter().enumerate() {
            let dz = c as f64 - fz;
            let along_z: [f64; 4] = std::array::from_fn(|l| az[l].mul_add(dz, mv[l]));
            for (b, wyb) in wy.iter().enumerate() {
                let dy = b as f64 - fy;
                let along_y: [f64; 4] = std::array::from_fn(|l| ay[l].mul_add(dy, along_z[l]));
                let wyz = wyb * wzc;
                let row = st.row(b, c, k.nx, k.ny);
                for (a, along_x) in along_x.iter().enumerate() {
                    // SAFETY: the stencil is on the grid (checked) and in the block the
                    // caller gave this thread.
                    let n = unsafe { &mut *grid.0.add(row + a) };
                    for l in 0..4 {
                        let x = along_y[l].mul_add(wx[a], along_x[l]);
                        n.0[l] = x.mul_add(wyz, n.0[l]);
                    }
                }
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The AVX2 block keys are the plain ones, for positions on the grid, before its origin
    /// (negative bases count as 0), past its end (the last block) and not finite.
    #[test]
    fn the_avx2_block_keys_are_the_plain_ones() {
        if !crate::math::has_avx2() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (origin, dx, nb) = (DVec3::new(-0.3, 0.1, 0.2), 0.05, [9, 7, 8]);
        let mut c = |n: usize| rng.random_range(-0.2..(n * 4) as f64 * dx - 0.1);
        let mut x: Vec<DVec3> = (0..2000)
            .map(|_| origin + DVec3::new(c(nb[0]), c(nb[1]), c(nb[2])))
            .collect();
        x.push(DVec3::new(f64::NAN, 0.5, 0.5));
        x.push(origin + DVec3::splat(0.5 * dx));
        // Past the last block (clamped to it), along each axis and far past (the conversion
        // out of range).
        x.push(origin + DVec3::new(100.0 * dx, 0.5, 0.5));
        x.push(origin + DVec3::new(0.5, 100.0 * dx, 0.5));
        x.push(origin + DVec3::new(0.5, 0.5, 100.0 * dx));
        x.push(origin + DVec3::splat(1e12));
        let keys = Keys {
            origin,
            inv_dx: 1.0 / dx,
            nb,
        };
        let [wide, plain] = [true, false].map(|avx2| {
            let mut b = vec![0; x.len()];
            keys.fill(&x, &mut b, avx2);
            b
        });
        let scalar: Vec<u32> = x.iter().map(|x| keys.key(*x)).collect();
        assert_eq!(plain, scalar);
        assert_eq!(wide, plain);
        assert!(plain.iter().any(|&b| b > 100) && plain.contains(&0));
        // Four at a time, given by axis (the four-lane transfers').
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::_mm256_setr_pd;
            let four = |q: &[DVec3]| {
                // SAFETY: the processor has AVX2 (checked above).
                unsafe {
                    let axis = |a: usize| _mm256_setr_pd(q[0][a], q[1][a], q[2][a], q[3][a]);
                    keys.key4_avx2([axis(0), axis(1), axis(2)])
                }
            };
            for (q, at) in x.chunks_exact(4).zip((0..).step_by(4)) {
                assert_eq!(four(q)[..], plain[at..at + 4], "{q:?}");
            }
            // The last four, past the grid (the fours above may stop short of them).
            let n = x.len();
            assert_eq!(
                four(&x[n - 4..])[..],
                plain[n - 4..],
                "the positions past the grid"
            );
        }
    }

    /// The reordering puts the particles in memory by block of their present positions,
    /// each block's by the cell of their stencil base, keeping their order within a cell;
    /// every particle's state moves with it.
    #[test]
    fn the_reorder_sorts_by_block_then_cell() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let p = super::super::Params::cube(20, 0.05);
        let keys = Keys::new(&p);
        let x: Vec<DVec3> = (0..5000)
            .map(|_| DVec3::from_array(std::array::from_fn(|_| rng.random_range(0.1..0.9))))
            .collect();
        let mut parts = Particles::at_rest(x.clone(), 1e-6, 1000.0);
        parts.plastic = (0..x.len()).map(|i| i as f64).collect();
        let mut sc = Scratch {
            block_of: x.iter().map(|&y| keys.key(y)).collect(),
            // As the last P2G left it: any order of the right length.
            order: (0..x.len() as u32).rev().collect(),
            ..Default::default()
        };
        sc.reorder(&mut parts, &keys);
        let cell = |y: DVec3| (keys.key(y), keys.cell(y));
        for (i, w) in parts.x.windows(2).enumerate() {
            let (a, b) = (cell(w[0]), cell(w[1]));
            assert!(a <= b, "particle {i}: {a:?} before {b:?}");
            // Within a cell, in the order they had (ids rising).
            if a == b {
                assert!(parts.id[i] < parts.id[i + 1]);
            }
        }
        for (i, &id) in parts.id.iter().enumerate() {
            assert_eq!(parts.x[i], x[id as usize]);
            assert_eq!(parts.plastic[i], id as f64);
            assert_eq!(sc.block_of[i], keys.key(parts.x[i]));
        }
        let cells: std::collections::BTreeSet<_> = parts.x.iter().map(|&y| cell(y)).collect();
        assert!(cells.len() > 1000, "{} cells", cells.len());
    }

    /// The sort in parts (three threads) gives the serial counting sort's order and starts:
    /// stable, by block, for keys in runs and scattered.
    #[test]
    fn the_sort_in_parts_is_the_serial_sort() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let blocks = 300;
        let mut keys: Vec<u32> = Vec::new();
        while keys.len() < 100_000 {
            let (b, len) = (rng.random_range(0..blocks as u32), rng.random_range(1..40));
            keys.extend(std::iter::repeat_n(b, len));
        }
        let mut sc = Scratch {
            block_of: keys.clone(),
            ..Default::default()
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        pool.install(|| sc.sort(blocks));
        let mut serial: Vec<u32> = (0..keys.len() as u32).collect();
        serial.sort_by_key(|&i| keys[i as usize]);
        assert_eq!(sc.order, serial);
        for b in 0..blocks {
            let at = sc.starts[b] as usize;
            let end = sc.starts[b + 1] as usize;
            assert!(
                sc.order[at..end]
                    .iter()
                    .all(|&i| keys[i as usize] == b as u32)
            );
        }
        assert_eq!(sc.starts[blocks] as usize, keys.len());
    }

    /// Every node P2G writes lies in a tile it lists as written: clearing those tiles clears
    /// the grid, though it visits only some of the tiles.
    #[test]
    fn the_written_tiles_hold_every_node_written() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (n, dx) = (24usize, 0.1);
        // Stencils up to node 13, in the tile after the last occupied block.
        let mut x = || rng.random_range(2.0 * dx..11.9 * dx);
        let positions: Vec<DVec3> = (0..3000).map(|_| DVec3::new(x(), x(), x())).collect();
        let mut parts = Particles::at_rest(positions, 1e-4, 1600.0);
        parts.v.iter_mut().for_each(|v| *v = DVec3::X);
        let p = crate::mpm::Params::cube(n, dx);
        let (keys, k) = (Keys::new(&p), Consts::new(&p, 0.0, &parts));
        let mut sc = Scratch::default();
        keys.fill(&parts.x, sc.fresh_block_keys(parts.len()), false);
        sc.sort(keys.blocks());
        sc.find_tiles(&keys);
        let mut grid = vec![Node::default(); (n + 1).pow(3)];
        assert!(scatter_blocks(&parts, &sc, keys, k, &mut grid, false));
        let beyond = grid
            .iter()
            .enumerate()
            .filter(|(i, g)| i % (n + 1) > 11 && g.mass() > 0.0);
        assert!(
            beyond.count() > 0,
            "no stencil reaches past the occupied blocks"
        );
        assert!(
            sc.tiles.len() < keys.blocks() / 2,
            "{} tiles",
            sc.tiles.len()
        );
        sc.for_each_written_node(&mut grid, [n + 1; 3], |_, g| *g = Node::default());
        assert!(grid.iter().all(|g| *g == Node::default()));
    }

    /// The AVX2 scatter (both builds: AVX2, and with AVX-512VL's registers where the
    /// processor has them) and the plain one give the same grid, bit for bit (CI's machines
    /// have AVX2 and FMA, so the solver's tests run only a wide build; the plain one's fused
    /// multiply-adds are `f64::mul_add`, a library call where the processor has no FMA).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_scatter_is_the_plain_one() {
        if !crate::math::has_avx2_fma() {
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
            parts.tau[i] = m(1e4).as_mat3();
            parts.v[i] = m(1.0).x_axis;
        }
        let p = crate::mpm::Params::cube(n, dx);
        let (keys, k) = (Keys::new(&p), Consts::new(&p, 1e-4, &parts));
        let mut sc = Scratch::default();
        keys.fill(&parts.x, sc.fresh_block_keys(parts.len()), false);
        sc.sort(keys.blocks());
        let blocks = |b: usize| &sc.order[sc.starts[b] as usize..sc.starts[b + 1] as usize];
        type Build = unsafe fn(&Particles, &[u32], [usize; 3], Consts, Shared<Node>) -> bool;
        let mut builds: Vec<(&str, Build)> = vec![
            ("plain", |p, bl, h, k, g| unsafe {
                scatter(p, bl, h, k, g, false)
            }),
            ("dispatched", |p, bl, h, k, g| unsafe {
                scatter(p, bl, h, k, g, true)
            }),
            ("avx2", scatter_avx2),
        ];
        if crate::math::has_avx512vl() {
            builds.push(("avx512", scatter_avx512));
        }
        let grids: Vec<(&str, Vec<Node>)> = builds
            .iter()
            .map(|&(name, build)| {
                let mut g = vec![Node::default(); (n + 1).pow(3)];
                for b in 0..keys.blocks() {
                    // SAFETY: one thread; the grid has k's nodes; the processor has each
                    // build's features (checked above).
                    let done = unsafe {
                        build(&parts, blocks(b), keys.coords(b), k, Shared(g.as_mut_ptr()))
                    };
                    assert!(done);
                }
                (name, g)
            })
            .collect();
        let plain = &grids[0].1;
        // A block's particles given as another's: refused before any is scattered.
        let b = (0..keys.blocks()).find(|&b| !blocks(b).is_empty()).unwrap();
        let mut g = vec![Node::default(); (n + 1).pow(3)];
        let elsewhere = keys.coords((b + 1) % keys.blocks());
        // SAFETY: as above.
        let done = unsafe {
            scatter(
                &parts,
                blocks(b),
                elsewhere,
                k,
                Shared(g.as_mut_ptr()),
                true,
            )
        };
        assert!(!done && g.iter().all(|n| *n == Node::default()));
        assert!(plain.iter().any(|n| n.mass() > 0.0));
        for (name, wide) in &grids[1..] {
            for (a, b) in wide.iter().zip(plain) {
                assert_eq!(a.0.map(f64::to_bits), b.0.map(f64::to_bits), "{name}");
            }
        }
    }
}
