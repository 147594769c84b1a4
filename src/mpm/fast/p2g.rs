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
//! three indices (8 colours), and a block runs after the blocks of earlier colours that share
//! nodes with it (its neighbours, each of another colour): alone, colour by colour; in
//! parallel, each block by the thread that owns its particles (`crate::mpm::owner_bounds`), as
//! soon as those are done ([`scatter_owned`]), without a wait for the whole colour. Either
//! way the sum at a node is taken in a fixed order (colour, then block, then particle in
//! sorted order), so the result does not depend on the number of threads.
//!
//! Where the processor has AVX-512, four particles in a row of a block with one stencil base
//! (a cell's: the reorder puts them together) add their four shares of a node together
//! before it (`scatter_avx512`, two particles a 512-bit register), and the node is read and
//! written once for the four; elsewhere each share is added to the node in turn. Both orders
//! are fixed, but they round differently: the MC column's runout (`scenes/column_collapse.toml`,
//! `sand_mc30`) is 2.4577803242 with AVX-512 and 2.4577803267 with AVX2
//! (`SANDHOM_SIMD=avx2` on the same processor), the same at any thread count on either. (In AVX2's sixteen registers the fours measured slower than one
//! particle at a time, so AVX2 keeps the one-at-a-time order.)
//!
//! The blocks come from the last G2P, which keys each particle by the position it moves it
//! to ([`Keys`]); only before the first step are they worked out here. The race freedom does
//! not rest on them: each particle's stencil is checked against its block before it is
//! scattered, and a particle found outside (the positions were changed between steps) sends
//! P2G back to key and sort every particle afresh.
//!
//! Only the tiles of 4×4×4 nodes the blocks' stencils reach are cleared (the next step) and
//! updated ([`Scratch::for_each_written_row`]); the rest of the grid stays zero. Clearing and
//! updating every node cost 7% of a step with the column collapse on a 64³ grid.

use glam::{DMat3, DVec3, Mat3};
use rayon::prelude::*;

use crate::mpm::{Node, Particles, Solver, Stencil};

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
    /// The thread that owns each of `tiles` (`crate::mpm::owner_bounds`: the owner of the block
    /// of the same coordinates, by where its particles start in `order`), in the pool of the
    /// step that listed them.
    tile_owner: Vec<u32>,
    /// The threads' shares of `order` (`crate::mpm::owner_bounds`) that `tile_owner` and the
    /// scatter's blocks go by, found with `tiles`.
    owners: Vec<usize>,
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
    pub(crate) fn fresh_block_keys(&mut self, n: usize) -> &mut [u32] {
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
            self.by_colour[colour([bx, by, bz])].push(b as u32);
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
        self.owners = crate::mpm::owner_bounds(self.order.len(), rayon::current_num_threads());
        let (starts, owners) = (&self.starts, &self.owners);
        self.tile_owner.clear();
        self.tile_owner.extend(
            self.tiles
                .iter()
                .map(|&t| owner_of(owners, starts[keys.index(t) as usize])),
        );
    }

    /// The written nodes back to zero (the whole grid is then zero): row by row, each a
    /// fill of a few nodes (node by node, 1.4 ns a particle-step at 1 thread on the 64³
    /// bench).
    fn clear_written(&self, grid: &mut [Node], nodes: [usize; 3]) {
        self.for_each_written_row(grid, nodes, |_, row| row.fill(Node::default()));
    }

    /// `f` on each row of nodes along x (its first node's grid coordinates, its nodes) of
    /// the tiles the last P2G wrote, tiles in parallel, asking for the next tile's nodes
    /// meanwhile.
    pub(crate) fn for_each_written_row(
        &self,
        grid: &mut [Node],
        nodes: [usize; 3],
        f: impl Fn([usize; 3], &mut [Node]) + Sync,
    ) {
        assert_eq!(grid.len(), nodes[0] * nodes[1] * nodes[2]);
        assert_eq!(self.tiles.len(), self.tile_owner.len());
        let shared = Shared(grid.as_mut_ptr());
        let (tiles, owners) = (&self.tiles, &self.tile_owner);
        rayon::broadcast(|ctx| {
            // Modulo: the owners may have been found in a pool of more threads than this one.
            let (me, threads) = (ctx.index() as u32, ctx.num_threads() as u32);
            let mut mine = (0..tiles.len())
                .filter(|&t| owners[t] % threads == me)
                .peekable();
            while let Some(t) = mine.next() {
                let tile = tiles[t];
                if let Some(&next) = mine.peek() {
                    let corner = tiles[next].map(|c| BLOCK as usize * c);
                    prefetch_nodes(shared.0, corner, BLOCK as usize, nodes);
                }
                let corner = tile.map(|c| BLOCK as usize * c);
                let end = |a: usize| (corner[a] + BLOCK as usize).min(nodes[a]);
                let len = end(0) - corner[0];
                for k in corner[2]..end(2) {
                    for j in corner[1]..end(1) {
                        let n = corner[0] + nodes[0] * (j + nodes[1] * k);
                        // SAFETY: the row's nodes n..n + len are within `nodes` along each
                        // axis, so within the grid (asserted); the tiles are distinct
                        // (`find_tiles`), so no other task has them.
                        let row = unsafe { std::slice::from_raw_parts_mut(shared.at(n), len) };
                        f([corner[0], j, k], row);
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
    /// samples on the prefetches of that state). By cell within the block as well (in
    /// creation order, neighbours along x alternate between two bases), so that a run of
    /// particles shares a stencil base (docs/perf.md for both).
    pub(crate) fn reorder(&mut self, parts: &mut Particles, keys: &Keys) {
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
        permute(&mut parts.c, &mut sp.mat3_f32, o);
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
        let avx2 = crate::math::has_avx2();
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
                keys.cells(x, run, cells, avx2);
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
        /// The runs of one block in `keys`: (block, length). Eight keys at a time where
        /// they are all the run's, compared together without a branch a key (the runs are
        /// long, the particles lying in memory by block): key by key, as `chunk_by`, the
        /// count took 0.6–0.8 ns a particle-step, this way 0.36–0.41 (1 thread, 64³ bench).
        fn runs(keys: &[u32]) -> impl Iterator<Item = (usize, u32)> + '_ {
            let mut at = 0;
            std::iter::from_fn(move || {
                let b = *keys.get(at)?;
                let mut end = at + 1;
                while let Some(next) = keys.get(end..end + 8)
                    && next.iter().fold(true, |same, &k| same & (k == b))
                {
                    end += 8;
                }
                while keys.get(end) == Some(&b) {
                    end += 1;
                }
                let run = (b as usize, (end - at) as u32);
                at = end;
                Some(run)
            })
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
                    let at = fill[b];
                    // SAFETY: part `part`'s particles of block b go to `at..at + len`, within
                    // `order` (the counts add up to n) and apart from every other part's and
                    // block's.
                    let run = unsafe {
                        std::slice::from_raw_parts_mut(order.at(at as usize), len as usize)
                    };
                    // A run's indices in a row, as a slice (a store at a time through `at`,
                    // each index waited on reading `fill[b]` back: 1.8 ns a particle-step,
                    // 2% of a step at 1 thread).
                    for (k, o) in run.iter_mut().enumerate() {
                        *o = i + k as u32;
                    }
                    (fill[b], i) = (at + len, i + len);
                }
            });
    }
}

/// Ask for the cache lines of the grid's nodes from `corner` (grid coordinates), `span`
/// along each axis (cut at the grid's end): each row of `span` nodes from its first line,
/// a line at a time. The rows lie a grid row apart, and the visits that call this jump
/// from one region to the next, where the hardware's prefetch does not follow: the grid
/// update and the clearing ask for the next tile's nodes, the scatter for the next block's
/// (docs/perf.md).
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
pub(crate) struct Keys {
    origin: DVec3,
    inv_dx: f64,
    /// Blocks along each axis.
    nb: [usize; 3],
}

impl Keys {
    pub(crate) fn new(p: &crate::mpm::Params) -> Self {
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
    pub(crate) fn prefetch_block(&self, grid: *const Node, b: u32, nodes: [usize; 3]) {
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
        let at = |x: f64| (crate::mpm::floor(x - 0.5) as i64).max(0);
        [at(r.x), at(r.y), at(r.z)]
    }

    /// The cell of position `x`'s stencil base in its block (x fastest, `0..CELLS`).
    #[inline(always)]
    fn cell(&self, x: DVec3) -> u32 {
        let [bx, by, bz] = self.base(x).map(|b| (b % BLOCK) as u32);
        bx + BLOCK as u32 * (by + BLOCK as u32 * bz)
    }

    /// [`Keys::cell`] with the three axes side by side in one AVX2 register, as
    /// [`Keys::key_avx2`]: the same cell for every base that fits an i32 (the floors are
    /// exact, `max` gives 0 for a NaN base as the scalar conversion does, and the base is not
    /// negative, so `% BLOCK` is `& 3`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn cell_avx2(&self, x: DVec3) -> u32 {
        use std::arch::x86_64::*;
        let c = _mm_and_si128(self.base_avx2(x), _mm_set1_epi32(BLOCK as i32 - 1));
        let at = |k: i32| k as u32;
        let b = BLOCK as u32;
        at(_mm_extract_epi32::<0>(c))
            + b * (at(_mm_extract_epi32::<1>(c)) + b * at(_mm_extract_epi32::<2>(c)))
    }

    /// [`Keys::base`] in the lanes x, y, z of an AVX2 register, as i32 (negatives, and the
    /// base of a NaN coordinate, as 0: `max` gives its second operand for a NaN).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    fn base_avx2(&self, x: DVec3) -> std::arch::x86_64::__m128i {
        use std::arch::x86_64::*;
        let (_, base) = crate::mpm::base_avx2(x, self.origin, self.inv_dx);
        _mm256_cvttpd_epi32(_mm256_max_pd(base, _mm256_setzero_pd()))
    }

    /// The cells ([`Keys::cell`]) of the particles `run` at positions `x`, into `out`
    /// (scalar, the reorder's sort by cell took 1.0–1.2 ns a particle-step at 1 thread on
    /// the 64³ bench).
    fn cells(&self, x: &[DVec3], run: &[u32], out: &mut Vec<u32>, avx2: bool) {
        out.clear();
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            #[target_feature(enable = "avx2")]
            fn wide(keys: &Keys, x: &[DVec3], run: &[u32], out: &mut Vec<u32>) {
                out.extend(run.iter().map(|&i| keys.cell_avx2(x[i as usize])));
            }
            // SAFETY: the processor has AVX2.
            return unsafe { wide(self, x, run, out) };
        }
        let _ = avx2;
        out.extend(run.iter().map(|&i| self.cell(x[i as usize])));
    }

    /// The block of position `x`.
    #[inline(always)]
    pub(crate) fn key(&self, x: DVec3) -> u32 {
        let [bx, by, bz] = self.base(x);
        self.index([bx, by, bz].map(|b| (b / BLOCK) as usize))
    }

    /// [`Keys::key`] with the three axes side by side in one AVX2 register (the scalar
    /// form's saturating conversions cost 5% of a step). The same key: the floors are exact
    /// and `max` gives its second operand, 0, for a NaN base as the scalar conversion does.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(crate) fn key_avx2(&self, x: DVec3) -> u32 {
        use std::arch::x86_64::*;
        let q = _mm_srli_epi32::<2>(self.base_avx2(x));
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
    pub(crate) fn key4_avx2(&self, x: [std::arch::x86_64::__m256d; 3]) -> [u32; 4] {
        use std::arch::x86_64::*;
        let nb = self.nb.map(|n| _mm_set1_epi32(n as i32));
        let one = _mm_set1_epi32(1);
        let inv_dx = _mm256_set1_pd(self.inv_dx);
        let at = |a: usize| {
            let (_, base) = crate::mpm::coords_avx2(x[a], _mm256_set1_pd(self.origin[a]), inv_dx);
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
/// the scatter, module doc; a tile's in [`Scratch::for_each_written_row`]) and the sort's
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
    fn new(p: &crate::mpm::Params, dt: f64, parts: &Particles) -> Self {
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
        sc.clear_written(grid, nodes);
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
    // In parallel, each block by its owner as soon as it may start.
    if rayon::current_num_threads() > 1 {
        return scatter_owned(parts, sc, keys, k, shared, wide);
    }
    // Alone, colour by colour without the pool's splitting (2% of P2G at 1 thread): block
    // `at` of a colour's list, asking first for the nodes of the next.
    let (order, starts) = (&sc.order, &sc.starts);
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
    sc.by_colour
        .iter()
        .all(|mine| (0..mine.len()).all(|at| one(mine, at)))
}

/// The colour of block coordinates `b` (module doc).
#[inline(always)]
fn colour(b: [usize; 3]) -> usize {
    (b[0] & 1) | ((b[1] & 1) << 1) | ((b[2] & 1) << 2)
}

/// `f` on each block with particles whose nodes block `b` (coordinates) shares: the 26 around
/// it (a block writes its cells' nodes and the two layers after them, so blocks 1 apart along
/// every axis share nodes and blocks 2 apart along some axis do not).
#[inline(always)]
fn for_each_neighbour(
    keys: &Keys,
    starts: &[u32],
    b: [usize; 3],
    mut f: impl FnMut(usize, [usize; 3]),
) {
    let nb = keys.nb;
    for dz in 0..3 {
        for dy in 0..3 {
            for dx in 0..3 {
                if (dx, dy, dz) == (1, 1, 1) {
                    continue;
                }
                // Block b + (dx, dy, dz) − 1, if on the grid of blocks.
                let shifted = [b[0] + dx, b[1] + dy, b[2] + dz];
                if (0..3).any(|a| shifted[a] == 0 || shifted[a] > nb[a]) {
                    continue;
                }
                let n = shifted.map(|c| c - 1);
                let i = keys.index(n) as usize;
                if starts[i + 1] > starts[i] {
                    f(i, n);
                }
            }
        }
    }
}

/// The thread whose particles (`bounds`, `crate::mpm::owner_bounds`) hold position `at` of the
/// sorted order.
fn owner_of(bounds: &[usize], at: u32) -> u32 {
    let t = bounds.partition_point(|&b| b <= at as usize);
    (t.max(1) - 1).min(bounds.len().saturating_sub(2)) as u32
}

/// [`scatter_blocks`] at 2 or more threads: each block by the thread that owns its particles
/// (`crate::mpm::owner_bounds`), a thread's blocks in colour order, each started once the blocks
/// of earlier colours it shares nodes with are done (a count a block, which each of them
/// brings down when done), so each node gets its blocks' shares in colour order, as with the
/// colours one after the other: the same bits. No deadlock: a thread waits only on blocks of
/// lower colours, and the thread that owns such a block has done its own blocks of lower
/// colours still before it.
///
/// Colour by colour, with a wait at the end of each, the thread done first waited for the
/// other's last block eight times a step, 8–10% of the scatter at 2 threads; each block
/// handed to the pool when ready (rayon's stealing, before the owners) took the 2-thread
/// step to 54 ns a particle where the host ran the vCPUs far apart (owned: 48.5; near, 44.8
/// and 44.5; `crate::mpm::owner_bounds`).
fn scatter_owned(
    parts: &Particles,
    sc: &Scratch,
    keys: Keys,
    k: Consts,
    shared: Shared<Node>,
    wide: bool,
) -> bool {
    use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
    let (order, starts) = (&sc.order[..], &sc.starts[..]);
    let bounds = &sc.owners[..];
    let threads = bounds.len() - 1;
    let pending: Vec<AtomicU32> = (0..keys.blocks()).map(|_| AtomicU32::new(0)).collect();
    let mut lists = vec![Vec::new(); threads];
    for mine in &sc.by_colour {
        for &b in mine {
            let at = keys.coords(b as usize);
            let c = colour(at);
            let mut before = 0;
            for_each_neighbour(&keys, starts, at, |_, n| before += u32::from(colour(n) < c));
            pending[b as usize].store(before, Ordering::Relaxed);
            lists[owner_of(bounds, starts[b as usize]) as usize].push(b as usize);
        }
    }
    // Within a colour, the blocks nearest the thread's slab's ends first: those are the
    // ones the next colour's blocks of the neighbouring slab wait for.
    for (t, list) in lists.iter_mut().enumerate() {
        let (lo, hi) = (bounds[t], bounds[t + 1]);
        let edge = |b: usize| {
            let at = starts[b] as usize;
            at.saturating_sub(lo).min(hi.saturating_sub(at))
        };
        list.sort_by_key(|&b| (colour(keys.coords(b)), edge(b)));
    }
    let failed = AtomicBool::new(false);
    // Set by a thread that panics (a stencil off the grid, `Home::holds`), so that the
    // others stop waiting for its blocks and the broadcast passes the panic on.
    let abandoned = AtomicBool::new(false);
    struct Abandon<'a>(&'a AtomicBool);
    impl Drop for Abandon<'_> {
        fn drop(&mut self) {
            if std::thread::panicking() {
                self.0.store(true, Ordering::Release);
            }
        }
    }
    rayon::broadcast(|ctx| {
        let _abandon = Abandon(&abandoned);
        for &b in &lists[ctx.index()] {
            let mut spins = 0u32;
            while pending[b].load(Ordering::Acquire) != 0 {
                if abandoned.load(Ordering::Acquire) {
                    return;
                }
                // More threads than cores: let the one waited for run.
                spins += 1;
                if spins.is_multiple_of(1024) {
                    std::thread::yield_now();
                }
                std::hint::spin_loop();
            }
            let at = keys.coords(b);
            if !failed.load(Ordering::Relaxed) {
                let block = &order[starts[b] as usize..starts[b + 1] as usize];
                // SAFETY: the grid has k's nodes; the blocks sharing nodes with this one are
                // done or wait for it.
                if !unsafe { scatter(parts, block, at, k, shared, wide) } {
                    failed.store(true, Ordering::Relaxed);
                }
            }
            let c = colour(at);
            for_each_neighbour(&keys, starts, at, |n, nc| {
                if colour(nc) > c {
                    pending[n].fetch_sub(1, Ordering::AcqRel);
                }
            });
        }
    });
    !failed.load(Ordering::Relaxed)
}

/// How many particles ahead [`scatter`] asks for a particle's state. A block's particles
/// lie in memory by creation order, so the state reads jump and the hardware prefetcher
/// does not follow them; without the hint, P2G waited on them (perf: 30% of its samples at
/// the loads of C and τ, which come from L3).
const PREFETCH_AHEAD: usize = 8;

/// The particles of `block` in order, each with its stencil (from `stencil`), one at a time
/// (`one`), or with `FOURS` four at a time (`four`) where the next four share a stencil base
/// (the grouping of [`scatter_avx512`]); asking for the state of the particle
/// [`PREFETCH_AHEAD`] later meanwhile. False, before the particle is given, at the first
/// (with `FOURS`, of those up to three ahead) whose stencil base is not in the block at
/// block coordinates `home`.
///
/// # Panics
/// If a particle's stencil is off the grid (the solver stops a step before that; this keeps
/// the unchecked node writes in bounds whatever the caller did with the particles).
#[inline(always)]
fn for_each_particle<const FOURS: bool>(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    stencil: impl Fn(DVec3) -> Stencil,
    mut one: impl FnMut(&Stencil, usize),
    mut four: impl FnMut(&[Stencil; 4], [usize; 4]),
) -> bool {
    // One length for the state P2G reads, so that the check of x[i] covers the others.
    let n = parts.x.len();
    assert!(parts.v.len() == n && parts.c.len() == n && parts.tau.len() == n);
    let home = Home::new(home, &k);
    if !FOURS {
        for (at, &pi) in block.iter().enumerate() {
            if let Some(&ahead) = block.get(at + PREFETCH_AHEAD) {
                prefetch(parts, ahead as usize);
            }
            let i = pi as usize;
            let st = stencil(parts.x[i]);
            if !home.holds(parts, &k, &st, i) {
                return false;
            }
            one(&st, i);
        }
        return true;
    }
    // The stencils of block[at..at + len], in a ring from `head`.
    let blank = Stencil {
        base: [0; 3],
        w: [[0.0; 3]; 3],
        f: [0.0; 3],
    };
    let (mut ring, mut index) = ([blank; 4], [0usize; 4]);
    let (mut at, mut head, mut len) = (0, 0, 0);
    loop {
        while len < 4 && at + len < block.len() {
            if let Some(&ahead) = block.get(at + len + PREFETCH_AHEAD) {
                prefetch(parts, ahead as usize);
            }
            let i = block[at + len] as usize;
            let st = stencil(parts.x[i]);
            if !home.holds(parts, &k, &st, i) {
                return false;
            }
            let slot = (head + len) % 4;
            (ring[slot], index[slot]) = (st, i);
            len += 1;
        }
        if len == 0 {
            return true;
        }
        let base = ring[head].base;
        if len == 4 && ring.iter().all(|s| s.base == base) {
            if head != 0 {
                ring.rotate_left(head);
                index.rotate_left(head);
            }
            four(&ring, index);
            (at, head, len) = (at + 4, 0, 0);
        } else {
            one(&ring[head], index[head]);
            (at, head, len) = (at + 1, (head + 1) % 4, len - 1);
        }
    }
}

/// The block a scatter has (module doc), for the test that a particle's stencil is based in
/// it ([`Home::holds`]).
#[derive(Clone, Copy)]
struct Home {
    /// Block coordinates.
    at: [usize; 3],
    /// The block's first cell.
    first: [usize; 3],
    /// Every stencil based in the block is on the grid.
    interior: bool,
}

impl Home {
    fn new(at: [usize; 3], k: &Consts) -> Self {
        let b = BLOCK as usize;
        let first = at.map(|h| h * b);
        let nodes = [k.nx, k.ny, k.nz];
        let interior = (0..3).all(|a| first[a] + b - 1 < nodes[a].saturating_sub(2));
        Self {
            at,
            first,
            interior,
        }
    }

    /// Whether particle `i`'s stencil `st` has its base in the block. In an interior block
    /// that is the base's offsets from the first cell, or-ed, under [`BLOCK`] (divisions
    /// with `Stencil::on`'s three branches took a tenth of the scatter, docs/perf.md);
    /// elsewhere, and where that fails, the stencil is checked on the grid first.
    ///
    /// # Panics
    /// If the stencil is off the grid ([`for_each_particle`]).
    #[inline(always)]
    fn holds(&self, parts: &Particles, k: &Consts, st: &Stencil, i: usize) -> bool {
        let b = BLOCK as usize;
        let off = |a: usize| st.base[a].wrapping_sub(self.first[a]);
        if self.interior && (off(0) | off(1) | off(2)) < b {
            return true;
        }
        assert!(
            st.on([k.nx, k.ny, k.nz]),
            "particle {i} at {} m: its stencil is off the grid",
            parts.x[i]
        );
        [st.base[0] / b, st.base[1] / b, st.base[2] / b] == self.at
    }
}

/// Particle i's affine matrix `(m_p C + stress_k τ) dx` (the scatter's, per entry).
#[inline(always)]
fn affine_of(parts: &Particles, i: usize, k: &Consts) -> DMat3 {
    (parts.c[i].as_dmat3() * k.m_p + parts.tau[i].as_dmat3() * k.stress_k) * k.dx
}

/// A particle's terms of the scatter in AVX2 registers, lane 3 the mass's
/// ([`scatter_body`]): `along_x[a] = A_x w_a d_a`, the affine columns A_y and A_z, and
/// `(m v, m)`.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Terms {
    along_x: [std::arch::x86_64::__m256d; 3],
    ay: std::arch::x86_64::__m256d,
    az: std::arch::x86_64::__m256d,
    mv: std::arch::x86_64::__m256d,
}

/// Particle `i`'s affine columns A_x, A_y, A_z (`affine_of`, column by column: the same
/// products) and `(m v, m)`, in AVX2 registers.
///
/// # Safety
/// The processor has AVX2 and FMA (inlined into a build with them); `i` is a particle.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn affine_avx2(parts: &Particles, k: &Consts, i: usize) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    // SAFETY (every block): the caller's; column j is the three f32 from 3j of a Mat3 (C's
    // and τ's), nine of them, and the mask keeps the fourth lane of each load off. The f32
    // to f64 is exact.
    unsafe {
        let (mul, add, set) = (_mm256_mul_pd, _mm256_add_pd, _mm256_set1_pd);
        let three = _mm_setr_epi32(-1, -1, -1, 0);
        let (cp, tp) = (
            parts.c[i..].as_ptr() as *const f32,
            parts.tau[i..].as_ptr() as *const f32,
        );
        // A macro, not a closure: as a closure (with C's loads converted too), it was
        // built on its own, outside the caller's AVX2 build, each intrinsic a call (P2G
        // 2.5x slower).
        macro_rules! column {
            ($j:expr) => {{
                let c = _mm256_cvtps_pd(_mm_maskload_ps(cp.add(3 * $j), three));
                let t = _mm256_cvtps_pd(_mm_maskload_ps(tp.add(3 * $j), three));
                mul(add(mul(c, set(k.m_p)), mul(t, set(k.stress_k))), set(k.dx))
            }};
        }
        let v = parts.v[i] * k.m_p;
        [
            column!(0),
            column!(1),
            column!(2),
            _mm256_set_pd(k.m_p, v.z, v.y, v.x),
        ]
    }
}

/// Particle `i`'s [`Terms`] with stencil `st`.
///
/// # Safety
/// As [`affine_avx2`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn terms_avx2(parts: &Particles, k: &Consts, st: &Stencil, i: usize) -> Terms {
    use std::arch::x86_64::*;
    let (mul, set) = (_mm256_mul_pd, _mm256_set1_pd);
    // SAFETY: the caller's.
    let [ax, ay, az, mv] = unsafe { affine_avx2(parts, k, i) };
    let (wx, fx) = (st.w[0], st.f[0]);
    // SAFETY: the caller's.
    let along_x = unsafe {
        [
            mul(ax, set(wx[0] * (0.0 - fx))),
            mul(ax, set(wx[1] * (1.0 - fx))),
            mul(ax, set(wx[2] * (2.0 - fx))),
        ]
    };
    Terms {
        along_x,
        ay,
        az,
        mv,
    }
}

/// One particle to the grid ([`scatter_body`]'s one, one node a register).
///
/// # Safety
/// The processor has AVX2 and FMA; `st` is on the grid, in a block this thread has.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::needless_range_loop)] // the stencil's axes by index read best here
unsafe fn one_avx2(t: &Terms, st: &Stencil, k: &Consts, grid: Shared<Node>) {
    use std::arch::x86_64::*;
    // SAFETY (every block): the caller's; row + a is node (a, b, c) of the stencil, on the
    // grid, and a Node is four f64 aligned to 32 bytes.
    unsafe {
        let (set, fma) = (_mm256_set1_pd, _mm256_fmadd_pd);
        let ([wx, wy, wz], [_, fy, fz]) = (st.w, st.f);
        let wxv = [set(wx[0]), set(wx[1]), set(wx[2])];
        let first = st.row(0, 0, k.nx, k.ny);
        for (c, wzc) in wz.iter().enumerate() {
            let along_z = fma(t.az, set(c as f64 - fz), t.mv);
            for (b, wyb) in wy.iter().enumerate() {
                let along_y = fma(t.ay, set(b as f64 - fy), along_z);
                let wyz = set(wyb * wzc);
                let row = first + b * k.nx + c * k.nx * k.ny;
                for a in 0..3 {
                    let x = fma(along_y, wxv[a], t.along_x[a]);
                    let n = grid.0.add(row + a) as *mut f64;
                    _mm256_store_pd(n, fma(x, wyz, _mm256_load_pd(n)));
                }
            }
        }
    }
}

/// [`scatter_body`] (one particle at a time) in AVX2 registers, one node a register: the
/// same products, sums and fused multiply-adds in the same order, so the same bits. (Fours
/// as [`scatter_avx512`]'s, in AVX2's sixteen registers: P2G 0.79x, with the four's terms in
/// the stack; in two passes of two particles, 0.77x.)
///
/// # Safety
/// The processor has AVX2 and FMA; the rest as [`scatter`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn scatter_avx2(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    grid: Shared<Node>,
) -> bool {
    let stencil = |x: DVec3| Stencil::at_avx2(x, k.origin, k.inv_dx);
    // SAFETY: the processor has the build's features; the particles are the block's
    // (for_each_particle), their stencils on the grid, in this thread's block.
    let one =
        |st: &Stencil, i: usize| unsafe { one_avx2(&terms_avx2(parts, &k, st, i), st, &k, grid) };
    for_each_particle::<false>(parts, block, home, k, stencil, one, |_, _| {})
}

/// [`scatter_avx2`] where the processor has AVX-512F/VL, its walk written for this build:
/// the next four particles' grid coordinates, stencil base and weights found side by side in
/// lanes (one particle a lane), and a four's particles two to a 512-bit register (0 and 1,
/// 2 and 3), so that a node's four shares take two multiply-adds for the moves, one product
/// and one multiply-add for the weights, and the two halves' sum. The same grouping
/// ([`for_each_particle`]'s) and the same operations lane by lane, so the same bits.
///
/// # Safety
/// The processor has AVX2, FMA and AVX-512F/VL; the rest as [`scatter`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl")]
unsafe fn scatter_avx512(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    grid: Shared<Node>,
) -> bool {
    use std::arch::x86_64::*;
    let set = _mm256_set1_pd;
    let n = parts.x.len();
    assert!(parts.v.len() == n && parts.c.len() == n && parts.tau.len() == n);
    let nodes = [k.nx, k.ny, k.nz];
    let bl = BLOCK as usize;
    let home = Home::new(home, &k);
    let inv_dx = set(k.inv_dx);
    let origin = [set(k.origin.x), set(k.origin.y), set(k.origin.z)];
    let mut at = 0;
    while at < block.len() {
        if at + 4 <= block.len() {
            let i = [
                block[at] as usize,
                block[at + 1] as usize,
                block[at + 2] as usize,
                block[at + 3] as usize,
            ];
            let x = [parts.x[i[0]], parts.x[i[1]], parts.x[i[2]], parts.x[i[3]]];
            let axis = |a: usize| {
                let lanes = _mm256_setr_pd(x[0][a], x[1][a], x[2][a], x[3][a]);
                crate::mpm::coords_avx2(lanes, origin[a], inv_dx)
            };
            let (ax, ay, az) = (axis(0), axis(1), axis(2));
            // The shared base along one axis, if the four lanes have one on the grid.
            let shared = |(_, b): (__m256d, __m256d), n: usize| crate::mpm::shared_base_avx2(b, n);
            if let (Some(bx), Some(by), Some(bz)) = (
                shared(ax, nodes[0]),
                shared(ay, nodes[1]),
                shared(az, nodes[2]),
            ) {
                if [bx / bl, by / bl, bz / bl] != home.at {
                    return false;
                }
                for l in 0..4 {
                    if let Some(&ahead) = block.get(at + l + PREFETCH_AHEAD) {
                        prefetch(parts, ahead as usize);
                    }
                }
                // SAFETY: the stencil (base bx, by, bz) is on the grid and in this thread's
                // block (checked); the particles are the block's.
                unsafe { four_avx512(parts, &k, i, [ax, ay, az], [bx, by, bz], grid) };
                at += 4;
                continue;
            }
        }
        if let Some(&ahead) = block.get(at + PREFETCH_AHEAD) {
            prefetch(parts, ahead as usize);
        }
        let i = block[at] as usize;
        let st = Stencil::at_avx2(parts.x[i], k.origin, k.inv_dx);
        if !home.holds(parts, &k, &st, i) {
            return false;
        }
        // SAFETY: as above.
        unsafe { one_avx2(&terms_avx2(parts, &k, &st, i), &st, &k, grid) };
        at += 1;
    }
    true
}

/// Four particles with the stencil base `base` to the grid, from their grid coordinates and
/// bases lane by lane (`coords`, [`crate::mpm::coords_avx2`]).
///
/// # Safety
/// The processor has AVX2, FMA and AVX-512F/VL; the stencil is on the grid and in a block this
/// thread has; `i` are particles.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
#[allow(clippy::needless_range_loop)] // the stencil's axes by index read best here
unsafe fn four_avx512(
    parts: &Particles,
    k: &Consts,
    i: [usize; 4],
    coords: [(std::arch::x86_64::__m256d, std::arch::x86_64::__m256d); 3],
    base: [usize; 3],
    grid: Shared<Node>,
) {
    use std::arch::x86_64::*;
    // SAFETY (every block): the caller's.
    unsafe {
        let (sub, mul, set) = (_mm256_sub_pd, _mm256_mul_pd, _mm256_set1_pd);
        let (mul2, fma2) = (_mm512_mul_pd, _mm512_fmadd_pd);
        let spread =
            |v: __m256d, idx: __m512i| _mm512_permutexvar_pd(idx, _mm512_castpd256_pd512(v));
        let halves = [
            _mm512_setr_epi64(0, 0, 0, 0, 1, 1, 1, 1),
            _mm512_setr_epi64(2, 2, 2, 2, 3, 3, 3, 3),
        ];
        let pair =
            |lo: __m256d, hi: __m256d| _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(lo), hi);
        // Per axis, lane p particle p: the offsets f and the weights (as `Stencil::at_avx2`).
        let stencil = |(r, b): (__m256d, __m256d)| {
            let f = sub(r, b);
            (crate::mpm::weights_avx2(f), f)
        };
        let ((wx, fx), (wy, fy), (wz, fz)) =
            (stencil(coords[0]), stencil(coords[1]), stencil(coords[2]));
        // The affine columns and momentum of each particle; pair q: particles 2q and 2q + 1.
        // (Written out: as closures or a `map`, these were calls.)
        let m = [
            affine_avx2(parts, k, i[0]),
            affine_avx2(parts, k, i[1]),
            affine_avx2(parts, k, i[2]),
            affine_avx2(parts, k, i[3]),
        ];
        let mut pairs = [[_mm512_setzero_pd(); 2]; 4];
        for j in 0..4 {
            pairs[j] = [pair(m[0][j], m[1][j]), pair(m[2][j], m[3][j])];
        }
        let [ax, ay, az, mv] = pairs;
        // along_x[q][a] = A_x (w_a (a − f_x)), and w_a, per pair.
        let (mut along_x, mut wxp) = ([[_mm512_setzero_pd(); 3]; 2], [[_mm512_setzero_pd(); 3]; 2]);
        for a in 0..3 {
            let s = mul(wx[a], sub(set(a as f64), fx));
            for q in 0..2 {
                along_x[q][a] = mul2(ax[q], spread(s, halves[q]));
                wxp[q][a] = spread(wx[a], halves[q]);
            }
        }
        let first = k.nx * (base[1] + k.ny * base[2]) + base[0];
        for c in 0..3 {
            let dz = sub(set(c as f64), fz);
            let along_z = [
                fma2(az[0], spread(dz, halves[0]), mv[0]),
                fma2(az[1], spread(dz, halves[1]), mv[1]),
            ];
            for b in 0..3 {
                let dy = sub(set(b as f64), fy);
                let along_y = [
                    fma2(ay[0], spread(dy, halves[0]), along_z[0]),
                    fma2(ay[1], spread(dy, halves[1]), along_z[1]),
                ];
                let w = mul(wy[b], wz[c]);
                let wyz = [spread(w, halves[0]), spread(w, halves[1])];
                let row = first + b * k.nx + c * k.nx * k.ny;
                for a in 0..3 {
                    let x0 = fma2(along_y[0], wxp[0][a], along_x[0][a]);
                    let x1 = fma2(along_y[1], wxp[1][a], along_x[1][a]);
                    // [particle 0's + 2's, 1's + 3's]: t0 and t1 of `scatter_body`'s four.
                    let s = fma2(x1, wyz[1], mul2(x0, wyz[0]));
                    let sum =
                        _mm256_add_pd(_mm512_castpd512_pd256(s), _mm512_extractf64x4_pd::<1>(s));
                    let n = grid.0.add(row + a) as *mut f64;
                    _mm256_store_pd(n, _mm256_add_pd(_mm256_load_pd(n), sum));
                }
            }
        }
    }
}

/// Ask for the last cache line of each of particle `i`'s records that P2G reads: its first
/// line is mostly the last of the particle before it in memory (both lines asked for: 4 more
/// instructions a particle-step in the scatter, callgrind).
#[inline(always)]
fn prefetch(parts: &Particles, i: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        fn last_line<T>(v: &[T], i: usize) {
            // Not bounds-checked (four checks a particle): a prefetch does not access
            // memory, so an address past `v` would be harmless.
            let start = v.as_ptr().wrapping_add(i) as *const i8;
            // SAFETY: a prefetch does not access memory.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.wrapping_add(size_of::<T>() - 1)) };
        }
        last_line(&parts.x, i);
        last_line(&parts.v, i);
        last_line(&parts.c, i);
        last_line(&parts.tau, i);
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
    unsafe { scatter_body::<false>(parts, block, home, k, grid) }
}

/// A particle's terms in [`scatter_body`]: along_x, A_y, A_z, (m v, m).
type PlainTerms = ([[f64; 4]; 3], [f64; 4], [f64; 4], [f64; 4]);

/// [`scatter`]'s loop without AVX2: to node (a, b, c) of the stencil,
/// `w_b w_c (w_a (m v, m)_p + A d)` with A the affine matrix (lane 3, the mass's, zero) and
/// `d = x_i − x_p` in cells, as
///
/// ```text
///   along_y = (m v, m) + A_z d_c + A_y d_b   (once per stencil row)
///   x       = w_a along_y + A_x (w_a d_a)
///   node   += w_b w_c x
/// ```
///
/// in fused multiply-adds, `A_x (w_a d_a)` once per particle: three instructions a node in
/// the AVX2 build (against six as products and sums).
///
/// With `FOURS` (the order of [`scatter_avx512`], here its reference), four particles in a
/// row with the same stencil base (a cell's, in the reorder's order) add their shares of a
/// node together first, as `node + (fma(x_2, w_2, x_0 w_0) + fma(x_3, w_3, x_1 w_1))` with
/// `w_p` particle p's `w_b w_c`: the node is read and written once for the four, and two
/// particles go in one AVX-512 register.
#[inline(always)]
unsafe fn scatter_body<const FOURS: bool>(
    parts: &Particles,
    block: &[u32],
    home: [usize; 3],
    k: Consts,
    grid: Shared<Node>,
) -> bool {
    let stencil = |x: DVec3| Stencil::at(x, k.origin, k.inv_dx);
    let lanes = |v: DVec3, w: f64| [v.x, v.y, v.z, w];
    // A particle's terms: along_x, A_y, A_z, (m v, m).
    let terms = |st: &Stencil, i: usize| {
        let affine = affine_of(parts, i, &k);
        let (wx, fx) = (st.w[0], st.f[0]);
        let ax = lanes(affine.x_axis, 0.0);
        let along_x: [[f64; 4]; 3] = std::array::from_fn(|a| {
            let s = wx[a] * (a as f64 - fx);
            ax.map(|x| x * s)
        });
        let (ay, az) = (lanes(affine.y_axis, 0.0), lanes(affine.z_axis, 0.0));
        (along_x, ay, az, lanes(parts.v[i] * k.m_p, k.m_p))
    };
    // Particle p's x at node (a, b, c) and its w_b w_c.
    let share = |st: &Stencil, t: &PlainTerms, a: usize, b: usize, c: usize| {
        let (along_x, ay, az, mv) = t;
        let (dz, dy) = (c as f64 - st.f[2], b as f64 - st.f[1]);
        let x: [f64; 4] = std::array::from_fn(|l| {
            let along_y = ay[l].mul_add(dy, az[l].mul_add(dz, mv[l]));
            along_y.mul_add(st.w[0][a], along_x[a][l])
        });
        (x, st.w[1][b] * st.w[2][c])
    };
    let node = |st: &Stencil, a: usize, b: usize, c: usize| {
        // SAFETY: the stencil is on the grid (checked) and in the block the caller gave this
        // thread.
        unsafe { &mut *grid.0.add(st.row(b, c, k.nx, k.ny) + a) }
    };
    let one = |st: &Stencil, i: usize| {
        let t = terms(st, i);
        for (a, b, c) in stencil_nodes() {
            let (x, w) = share(st, &t, a, b, c);
            let n = node(st, a, b, c);
            for (n, x) in n.0.iter_mut().zip(x) {
                *n = x.mul_add(w, *n);
            }
        }
    };
    let four = |st: &[Stencil; 4], i: [usize; 4]| {
        let t = [0, 1, 2, 3].map(|p| terms(&st[p], i[p]));
        for (a, b, c) in stencil_nodes() {
            let s: [([f64; 4], f64); 4] = std::array::from_fn(|p| share(&st[p], &t[p], a, b, c));
            let n = node(&st[0], a, b, c);
            for l in 0..4 {
                let t0 = s[2].0[l].mul_add(s[2].1, s[0].0[l] * s[0].1);
                let t1 = s[3].0[l].mul_add(s[3].1, s[1].0[l] * s[1].1);
                n.0[l] += t0 + t1;
            }
        }
    };
    for_each_particle::<FOURS>(parts, block, home, k, stencil, one, four)
}

/// The stencil's nodes (a, b, c), a fastest.
fn stencil_nodes() -> impl Iterator<Item = (usize, usize, usize)> {
    (0..27).map(|n| (n % 3, (n / 3) % 3, n / 9))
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
        // The cells within the blocks, but for the last position's, whose base does not fit
        // an i32 (the reorder sees no particle off the grid: the step stops before it).
        let run: Vec<u32> = (0..x.len() as u32 - 1).collect();
        let [wide_cells, cells] = [true, false].map(|avx2| {
            let mut c = Vec::new();
            keys.cells(&x, &run, &mut c, avx2);
            c
        });
        assert_eq!(
            cells,
            run.iter()
                .map(|&i| keys.cell(x[i as usize]))
                .collect::<Vec<_>>()
        );
        assert_eq!(wide_cells, cells);
        assert!((0..CELLS as u32).all(|c| cells.contains(&c)));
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
        let p = crate::mpm::Params::cube(20, 0.05);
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
        sc.clear_written(&mut grid, [n + 1; 3]);
        assert!(grid.iter().all(|g| *g == Node::default()));
    }

    /// Each wide scatter gives the grid of the plain build of its order, bit for bit: the
    /// AVX2 one the one-at-a-time order, the AVX-512 one the order of fours (the plain build
    /// with `FOURS`), on particles that come in runs with one stencil base and alone (CI's
    /// machines have AVX2 and FMA, so the solver's tests run only a wide build; the plain
    /// one's fused multiply-adds are `f64::mul_add`, a library call where the processor has
    /// no FMA).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn each_wide_scatter_is_the_plain_one_of_its_order() {
        if !crate::math::has_avx2_fma() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (n, dx) = (12usize, 0.1);
        let mut x = |lo: f64| rng.random_range(lo..(n as f64 - 2.0) * dx);
        let mut positions: Vec<DVec3> = (0..500)
            .map(|_| DVec3::new(x(2.0 * dx), x(2.0 * dx), x(2.0 * dx)))
            .collect();
        // Runs of 1 to 9 particles with one stencil base, so that fours with a shared base
        // come up and runs that are not fours.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let cell = DVec3::new(
                rng.random_range(2..n - 3) as f64,
                rng.random_range(2..n - 3) as f64,
                rng.random_range(2..n - 3) as f64,
            );
            for _ in 0..rng.random_range(1..10) {
                // In the cell's upper half along each axis: its own stencil base.
                let within = DVec3::new(rng.random(), rng.random(), rng.random()) * 0.5 + 0.5;
                positions.push((cell + within) * dx);
            }
        }
        let mut parts = Particles::at_rest(positions, 1e-4, 1600.0);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut m =
            |s: f64| DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-s..s)));
        for i in 0..parts.len() {
            parts.c[i] = m(3.0).as_mat3();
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
        // Each build with the plain build of its order (index into `builds`).
        let mut builds: Vec<(&str, Build, usize)> = vec![
            (
                "plain",
                |p, bl, h, k, g| unsafe { scatter(p, bl, h, k, g, false) },
                0,
            ),
            ("plain fours", scatter_body::<true>, 1),
            ("avx2", scatter_avx2, 0),
        ];
        let avx512 = crate::math::has_avx512vl();
        let dispatched: Build = |p, bl, h, k, g| unsafe { scatter(p, bl, h, k, g, true) };
        builds.push(("dispatched", dispatched, usize::from(avx512)));
        if avx512 {
            builds.push(("avx512", scatter_avx512, 1));
        }
        let grids: Vec<(&str, Vec<Node>)> = builds
            .iter()
            .map(|&(name, build, _)| {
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
        // Fours came up: the grouping of the scatter's walk.
        let fours: usize = (0..keys.blocks())
            .map(|b| {
                let mut count = 0;
                let four = |_: &[Stencil; 4], _: [usize; 4]| count += 1;
                let stencil = |x: DVec3| Stencil::at(x, k.origin, k.inv_dx);
                for_each_particle::<true>(
                    &parts,
                    blocks(b),
                    keys.coords(b),
                    k,
                    stencil,
                    |_, _| {},
                    four,
                );
                count
            })
            .sum();
        assert!(fours > 100, "{fours} fours");
        for ((name, grid), &(_, _, reference)) in grids.iter().zip(&builds) {
            for (a, b) in grid.iter().zip(&grids[reference].1) {
                assert_eq!(a.0.map(f64::to_bits), b.0.map(f64::to_bits), "{name}");
            }
        }
        // The two orders differ (at round-off): the fours were taken.
        assert!(grids[0].1.iter().zip(&grids[1].1).any(|(a, b)| a != b));
    }
}
