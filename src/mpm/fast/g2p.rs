//! Grid to particle: APIC velocity and affine field,
//!
//! ```text
//!   v_p = Σ w_ip v_i,   C_p = (4/dx²) Σ w_ip v_i ⊗ (x_i − x_p),   x_p += Δt v_p,
//! ```
//!
//! in parallel, each thread over the particles it owns (`crate::mpm::owner_bounds`; each writes
//! only its own state), keying each particle by the block of its new position for the next
//! P2G's sort (`p2g::Keys`), four particles side by side where they share a stencil base
//! ([`transfer4_avx2`]); then, in a pass of its
//! own, the trial `F_E ← (I + Δt C_p) F_E` and the return mapping (`constitutive`), the
//! trial taken where the kernel reads F_E (taken in the transfers, F_E was read and written
//! twice a step). Reports the plastic
//! dissipation of the step (J), the time spent in the constitutive update, the first
//! particle that left the grid and the fastest particle's |v|² ([`Transferred`]).

use std::time::Instant;

use glam::{DMat3, DVec3, Mat3};

use super::p2g::Keys;
use crate::mpm::constitutive;
use crate::mpm::{Node, Owned, Solver, Stencil};

/// The step's transfers and constitutive update (module doc).
pub fn grid_to_particle(s: &mut Solver) -> Transferred {
    let p = s.params;
    let nodes = p.nodes();
    let (nx, ny) = (nodes[0], nodes[1]);
    let inv_dx = 1.0 / p.dx_m;
    let dt = s.dt;
    let grid = &s.grid.nodes[..];
    let wide = crate::math::has_avx2_fma();
    let material = &s.material;
    let vol = s.particles.volume_m3;
    let parts = &mut s.particles;
    // Built once: passed by value, each call stored it to the stack field by field and the
    // gather loaded it back in wider loads, which store forwarding cannot serve (perf: a
    // sixth of the gather's samples at that load).
    let frame = Frame { p, nx, ny, inv_dx };
    let keys = Keys::new(&p);
    let block_of = s.scratch.fresh_block_keys(parts.len());
    // Transfers: velocity, affine field, position; the block of the new position,
    // which the next P2G sorts by (`p2g::Scratch`); and the first particle whose new
    // position is off the grid (`crate::mpm::outside`), here rather than in a pass of its own.
    const RUN: usize = crate::mpm::OWNER_RUN;
    let threads = rayon::current_num_threads();
    let n = parts.len();
    let bounds = crate::mpm::owner_bounds(n, threads);
    let mine = (
        Owned::split(&mut parts.x, &bounds),
        Owned::split(&mut parts.v, &bounds),
        Owned::split(&mut parts.c, &bounds),
        Owned::split(block_of, &bounds),
    );
    let each: Vec<(Option<usize>, f64)> = rayon::broadcast(|ctx| {
        let t = ctx.index();
        let (x, v, c, block) = (
            mine.0.take(t),
            mine.1.take(t),
            mine.2.take(t),
            mine.3.take(t),
        );
        let (mut first, mut speed2) = (None, 0.0f64);
        for (r, (((x, v), c), block)) in (x.chunks_mut(RUN))
            .zip(v.chunks_mut(RUN))
            .zip(c.chunks_mut(RUN))
            .zip(block.chunks_mut(RUN))
            .enumerate()
        {
            let off = transfer_run(grid, &frame, &keys, dt, [x, v], c, block, wide);
            first = first.or(off.map(|i| bounds[t] + r * RUN + i));
            // The run's fastest, its velocities still in L1 (the order does not matter).
            speed2 = f64::max(speed2, fastest2(v));
        }
        (first, speed2)
    });
    let outside = each.iter().find_map(|e| e.0);
    let speed2 = each.iter().fold(0.0, |m, e| f64::max(m, e.1));
    // The constitutive update, timed as its own pass (run inside the transfers' pass, it
    // measured no faster). UPDATE_LANES particles at a time (side by side),
    // the last few alone, in fixed runs of SUM_RUN particles: each run sums its dissipation
    // in particle order and the runs' sums are added in order, so the total does not depend
    // on the thread count.
    let t0 = Instant::now();
    const SUM_RUN: usize = RUN;
    const _: () = assert!(SUM_RUN.is_multiple_of(constitutive::UPDATE_LANES_WIDE));
    let mine = (
        Owned::split(&mut parts.fe, &bounds),
        Owned::split(&mut parts.tau, &bounds),
        Owned::split(&mut parts.plastic, &bounds),
        Owned::split(&mut parts.basis, &bounds),
    );
    let c = &parts.c;
    let runs: Vec<Vec<f64>> = rayon::broadcast(|ctx| {
        let t = ctx.index();
        let state = (
            mine.0.take(t),
            mine.1.take(t),
            mine.2.take(t),
            mine.3.take(t),
        );
        let c = &c[bounds[t]..bounds[t + 1]];
        (state.0.chunks_mut(SUM_RUN))
            .zip(state.1.chunks_mut(SUM_RUN))
            .zip(state.2.chunks_mut(SUM_RUN))
            .zip(state.3.chunks_mut(SUM_RUN))
            .zip(c.chunks(SUM_RUN))
            .map(|((((fe, tau), plastic), basis), c)| {
                constitutive_run(material, dt, vol, (fe, tau, plastic, basis), c)
            })
            .collect()
    });
    let runs: Vec<f64> = runs.into_iter().flatten().collect();
    Transferred {
        dissipated_j: runs.iter().sum(),
        constitutive_s: t0.elapsed().as_secs_f64(),
        outside,
        speed2,
    }
}

/// The constitutive update of a run of particles after their transfers
/// (`constitutive::update_lanes_summed16` sixteen at a time where the processor runs it, the
/// rest by [`constitutive::UPDATE_LANES`], the last few alone): F_E, τ, the plastic strain
/// and the start basis in place; returns the run's dissipation (J), summed in particle order.
fn constitutive_run(
    material: &constitutive::Material,
    dt: f64,
    vol: f64,
    (fe, tau, plastic, basis): (&mut [DMat3], &mut [Mat3], &mut [f64], &mut [DMat3]),
    c: &[Mat3],
) -> f64 {
    const L: usize = constitutive::UPDATE_LANES;
    const W: usize = constitutive::UPDATE_LANES_WIDE;
    let mut dissipated = 0.0;
    // Sixteen at a time (two kernels' eight in one, where the processor runs it:
    // `constitutive::update_lanes_summed16`), the rest by eights.
    let (fe16, fe) = fe.as_chunks_mut::<W>();
    let (tau16, tau) = tau.as_chunks_mut::<W>();
    let (plastic16, plastic) = plastic.as_chunks_mut::<W>();
    let (basis16, basis) = basis.as_chunks_mut::<W>();
    let (c16, c) = c.as_chunks::<W>();
    for ((((fe, tau), plastic), basis), c) in fe16
        .iter_mut()
        .zip(tau16.iter_mut())
        .zip(plastic16.iter_mut())
        .zip(basis16.iter_mut())
        .zip(c16)
    {
        constitutive::update_lanes_summed16(
            material,
            constitutive::Step { c, dt },
            (fe, tau, basis),
            plastic,
            vol,
            &mut dissipated,
        );
    }
    for ((((fe, tau), plastic), basis), c) in fe
        .chunks_mut(L)
        .zip(tau.chunks_mut(L))
        .zip(plastic.chunks_mut(L))
        .zip(basis.chunks_mut(L))
        .zip(c.chunks(L))
    {
        let lanes = (
            <&mut [DMat3; L]>::try_from(&mut *fe),
            <&mut [Mat3; L]>::try_from(&mut *tau),
            <&mut [DMat3; L]>::try_from(&mut *basis),
            <&[Mat3; L]>::try_from(c),
            <&mut [f64; L]>::try_from(&mut *plastic),
        );
        if let (Ok(fe), Ok(tau), Ok(basis), Ok(c), Ok(plastic)) = lanes {
            constitutive::update_lanes_summed(
                material,
                constitutive::Step { c, dt },
                (fe, tau, basis),
                plastic,
                vol,
                &mut dissipated,
            );
        } else {
            for k in 0..fe.len() {
                let trial = constitutive::trial(c[k], dt, fe[k]);
                let u = constitutive::update_from(material, trial, &mut basis[k]);
                (fe[k], tau[k]) = (u.fe, u.tau.as_mat3());
                plastic[k] += u.plastic_strain;
                dissipated += u.dissipation_jm3 * vol;
            }
        }
    }
    dissipated
}

/// The largest |v|² of `v` (0 for none; a NaN is passed over, as by `f64::max`).
fn fastest2(v: &[DVec3]) -> f64 {
    let mut most = [0.0f64; 4];
    let (fours, rest) = v.as_chunks::<4>();
    for q in fours {
        for l in 0..4 {
            let s = q[l].length_squared();
            most[l] = if s > most[l] { s } else { most[l] };
        }
    }
    rest.iter()
        .map(|v| v.length_squared())
        .chain(most)
        .fold(0.0, f64::max)
}

/// What [`grid_to_particle`] reports.
pub struct Transferred {
    /// The plastic dissipation of the step, J.
    pub dissipated_j: f64,
    /// The time spent in the constitutive update, s.
    pub constitutive_s: f64,
    /// The first particle (by index) whose stencil left the grid, if any.
    pub outside: Option<usize>,
    /// The largest |v|² of the particles' new velocities (the next time step's).
    pub speed2: f64,
}

#[derive(Clone, Copy)]
struct Frame {
    p: crate::mpm::Params,
    nx: usize,
    ny: usize,
    inv_dx: f64,
}

/// The transfers of a run of particles: each one's velocity and affine field from the grid
/// ([`gather_body`]), its position moved by `dt`, and in `block` the block key of its new
/// position (`p2g::Keys`); returns the first particle of the run (its index in the run)
/// whose new position is off the grid (`crate::mpm::outside`). `wide`: the processor has AVX2
/// and FMA (`crate::math::has_avx2_fma`).
#[allow(clippy::too_many_arguments)]
fn transfer_run(
    grid: &[Node],
    f: &Frame,
    keys: &Keys,
    dt: f64,
    [x, v]: [&mut [DVec3]; 2],
    c: &mut [Mat3],
    block: &mut [u32],
    wide: bool,
) -> Option<usize> {
    #[cfg(target_arch = "x86_64")]
    if wide {
        /// In AVX2 registers, so that the key of the new position can be, too: in scalar
        /// code, its three floors' saturating conversions cost 6% of a step (perf). The
        /// run's loop is inside the build: called particle by particle, each call saved and
        /// restored six registers and read the frame's numbers again.
        #[target_feature(enable = "avx2,fma")]
        fn avx2_fma(
            grid: &[Node],
            f: &Frame,
            keys: &Keys,
            dt: f64,
            state: [&mut [DVec3]; 2],
            c: &mut [Mat3],
            block: &mut [u32],
        ) -> Option<usize> {
            let gather = |x: DVec3| gather_avx2(grid, x, f);
            let gather4 = |i: usize, state: Run<'_>| {
                // SAFETY: the processor has AVX2 and FMA (this build's).
                unsafe { transfer4_avx2(grid, f, keys, dt, i, state) }
            };
            let ahead = |b: u32| keys.prefetch_block(grid.as_ptr(), b, f.p.nodes());
            transfer_with(
                dt,
                &f.p,
                state,
                c,
                block,
                (gather, gather4),
                |x| keys.key_avx2(x),
                ahead,
            )
        }
        // SAFETY: the processor has AVX2 and FMA (`wide`).
        return unsafe { avx2_fma(grid, f, keys, dt, [x, v], c, block) };
    }
    let _ = wide;
    let gather = |x: DVec3| gather_body(grid, x, f);
    let none = |_: usize, _: Run<'_>| None;
    let ahead = |b: u32| keys.prefetch_block(grid.as_ptr(), b, f.p.nodes());
    transfer_with(
        dt,
        &f.p,
        [x, v],
        c,
        block,
        (gather, none),
        |x| keys.key(x),
        ahead,
    )
}

/// How many particles ahead [`transfer_with`] looks for the start of the next block.
const AHEAD: usize = 32;

/// [`transfer_run`] with the given gathers and key: `gather4(i, run)` does the whole transfer
/// of particles `i..i + 4` where it can and says which moved off the grid (bit l for
/// particle i + l), `None` where it cannot ([`transfer4_avx2`]; the plain build's never
/// can), and then `gather` takes particle i alone. `ahead(b)` asks for the nodes of block
/// `b`'s stencils (`p2g::Keys::prefetch_block`) where a particle [`AHEAD`] later starts a
/// block. The particles lie in memory by block ([`super::p2g::Scratch::reorder`]), so
/// `block` still holds, past the particle being moved, the keys the last sort went by:
/// where the gather goes next. (A stale key only asks for the wrong lines.) Each new
/// block's nodes come from L3 or memory, so asking for them early pays (docs/perf.md).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn transfer_with(
    dt: f64,
    p: &crate::mpm::Params,
    [x, v]: [&mut [DVec3]; 2],
    c: &mut [Mat3],
    block: &mut [u32],
    (gather, gather4): (
        impl Fn(DVec3) -> (DVec3, DMat3),
        impl Fn(usize, Run<'_>) -> Option<u32>,
    ),
    key: impl Fn(DVec3) -> u32,
    ahead: impl Fn(u32),
) -> Option<usize> {
    let mut first = None;
    let n = block.len();
    // One length for the run's state, so that the indexing below is not checked per particle.
    assert!(x.len() == n && v.len() == n && c.len() == n);
    // Where particle i + AHEAD starts a block, ask for that block's nodes.
    macro_rules! look_ahead {
        ($i:expr) => {{
            let i = $i;
            if i + AHEAD < n && block[i + AHEAD] != block[i + AHEAD - 1] {
                ahead(block[i + AHEAD]);
            }
        }};
    }
    // Particle i's velocity and C from the gather, its move, its block key and the test.
    macro_rules! finish {
        ($i:expr, $gathered:expr) => {{
            let i = $i;
            let (nv, nc) = $gathered;
            look_ahead!(i);
            let (x, v, c, b) = (&mut x[i], &mut v[i], &mut c[i], &mut block[i]);
            *v = nv;
            *c = nc.as_mat3();
            *x += nv * dt;
            *b = key(*x);
            if first.is_none() && crate::mpm::outside(p, *x) {
                first = Some(i);
            }
        }};
    }
    let mut i = 0;
    while i < n {
        if i + 4 <= n
            && let Some(off) = gather4(i, (&mut *x, &mut *v, &mut *c, &mut *block))
        {
            for k in i..i + 4 {
                look_ahead!(k);
            }
            if first.is_none() && off != 0 {
                first = Some(i + off.trailing_zeros() as usize);
            }
            i += 4;
            continue;
        }
        finish!(i, gather(x[i]));
        i += 1;
    }
    first
}

/// A run's positions, velocities, affine fields and block keys.
type Run<'a> = (
    &'a mut [DVec3],
    &'a mut [DVec3],
    &'a mut [Mat3],
    &'a mut [u32],
);

/// The transfers of particles `i..i + 4` of a run whose stencils share their base node,
/// side by side ([`transfer_with`]'s work but the prefetch): one particle a lane, each
/// node's velocity component broadcast to the four, one velocity component at a time; then
/// the moves, the block keys (`p2g::Keys::key4_avx2`) and the test against the grid
/// (`crate::mpm::outside`), in lanes. Each lane takes the same products, sums and fused
/// multiply-adds in the same order as [`gather_avx2`] (and [`gather_body`]) and the scalar
/// move, key and test for its particle, so the same bits. Returns the lanes whose new
/// position is off the grid (bit l, particle i + l); `None`, nothing written, where the four
/// bases differ (or one is off the grid, or not finite): the caller takes the particles one
/// by one.
///
/// The particles lie in memory by cell within each block (`p2g::Scratch::reorder`), so most
/// runs of four share a base (about 90% of the particles of the 64³ bench column).
///
/// # Safety
/// The processor has AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn transfer4_avx2(
    grid: &[Node],
    f: &Frame,
    keys: &Keys,
    dt: f64,
    i: usize,
    (xs, vs, cs, block): Run<'_>,
) -> Option<u32> {
    use std::arch::x86_64::*;
    let (mul, add, sub, set) = (_mm256_mul_pd, _mm256_add_pd, _mm256_sub_pd, _mm256_set1_pd);
    let inv_dx = set(f.inv_dx);
    let x: &[DVec3; 4] = xs[i..i + 4].try_into().ok()?;
    // Per axis, lane l particle l: r = (x − origin) / dx and the base floor(r − ½).
    let axis = |a: usize| crate::mpm::coords_avx2(axis_lanes(x, a), set(f.p.origin_m[a]), inv_dx);
    let (ax, ay, az) = (axis(0), axis(1), axis(2));
    let nodes = f.p.nodes();
    // The shared base along one axis, if the four lanes have one on the grid.
    let shared = |(_, b): (__m256d, __m256d), n: usize| crate::mpm::shared_base_avx2(b, n);
    let (bx, by, bz) = (
        shared(ax, nodes[0])?,
        shared(ay, nodes[1])?,
        shared(az, nodes[2])?,
    );
    assert!(grid.len() >= nodes[0] * nodes[1] * nodes[2]);
    // The weights and offsets, as `Stencil::at_avx2`.
    let stencil = |(r, b): (__m256d, __m256d)| {
        let fr = sub(r, b);
        (crate::mpm::weights_avx2(fr), fr)
    };
    let ((wx, fx), (wy, fy), (wz, fz)) = (stencil(ax), stencil(ay), stencil(az));
    let steps = (4 * f.nx, 4 * f.nx * f.ny);
    let first = f.nx * (by + f.ny * bz) + bx;
    // SAFETY: the stencil's first node is on the grid (checked above).
    let base = unsafe { (grid.as_ptr() as *const f64).add(4 * first) };
    let zero = _mm256_setzero_pd();
    let scale = set(4.0 * f.inv_dx);
    let mut v = [zero; 3];
    let mut cm = [[zero; 3]; 3];
    for comp in 0..3 {
        // SAFETY: each address is component `comp` of a node of the stencil, on the grid
        // (checked above).
        let [nv, c0, c1, c2] = unsafe {
            separable_sums(base.wrapping_add(comp), steps, [wx, wy, wz], |p| {
                _mm256_broadcast_sd(&*p)
            })
        };
        // `affine`: column a of C is (moment_a − v f_a) 4/dx, component `comp` here.
        let col = |m: __m256d, fa: __m256d| mul(sub(m, mul(nv, fa)), scale);
        v[comp] = nv;
        cm[0][comp] = col(c0, fx);
        cm[1][comp] = col(c1, fy);
        cm[2][comp] = col(c2, fz);
    }
    // The moves x + v Δt, the keys and the test, in lanes.
    let dtv = set(dt);
    // Written out: as a `map`, the closure was a call an axis.
    let moved = [
        add(axis_lanes(x, 0), mul(v[0], dtv)),
        add(axis_lanes(x, 1), mul(v[1], dtv)),
        add(axis_lanes(x, 2), mul(v[2], dtv)),
    ];
    let key = keys.key4_avx2(moved);
    let p = &f.p;
    let dxv = set(p.dx_m);
    let mut within = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    for (a, &xa) in moved.iter().enumerate() {
        let r = _mm256_div_pd(sub(xa, set(p.origin_m[a])), dxv);
        let lo = _mm256_cmp_pd::<_CMP_LE_OQ>(set(2.0), r);
        let hi = _mm256_cmp_pd::<_CMP_LE_OQ>(r, set(p.cells[a] as f64 - 2.0));
        within = _mm256_and_pd(within, _mm256_and_pd(lo, hi));
    }
    let off = (!_mm256_movemask_pd(within) & 0b1111) as u32;
    // SAFETY: particles i..i + 4 of the run (checked above, `x`), three f64 each for x and
    // v, stored as four particles' in a row.
    unsafe {
        store_strided(xs[i..].as_mut_ptr() as *mut f64, 3, moved);
        store_strided(vs[i..].as_mut_ptr() as *mut f64, 3, v);
    }
    store_c4_f32(&mut cs[i..i + 4], cm);
    block[i..i + 4].copy_from_slice(&key);
    Some(off)
}

/// The four lanes' C, column a component r in `cm[a][r]`, rounded to f32 (to nearest, as
/// `DMat3::as_mat3`) into `to[l]` (`Particles::c`): each lane vector to four f32, entries
/// 0–3 and 4–7 by 4×4 transposes and one 16-byte store a matrix each, entry 8 by lane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn store_c4_f32(to: &mut [Mat3], cm: [[std::arch::x86_64::__m256d; 3]; 3]) {
    use std::arch::x86_64::*;
    const { assert!(size_of::<Mat3>() == 9 * size_of::<f32>()) };
    let to: &mut [Mat3; 4] = (to.try_into()).expect("four matrices");
    let p = to.as_mut_ptr() as *mut f32;
    let e: [__m128; 9] = std::array::from_fn(|k| _mm256_cvtpd_ps(cm[k / 3][k % 3]));
    // SAFETY: matrix l's entry k is the f32 at 9 l + k (asserted: Mat3 is nine f32 by
    // columns); the 16-byte stores reach 9·3 + 4 + 3 = 34 at most, the scalars 9·3 + 8 = 35,
    // within the 36.
    unsafe {
        for at in [0, 4] {
            let (a, b, c, d) = (e[at], e[at + 1], e[at + 2], e[at + 3]);
            let (ab_lo, ab_hi) = (_mm_unpacklo_ps(a, b), _mm_unpackhi_ps(a, b));
            let (cd_lo, cd_hi) = (_mm_unpacklo_ps(c, d), _mm_unpackhi_ps(c, d));
            let rows = [
                _mm_movelh_ps(ab_lo, cd_lo),
                _mm_movehl_ps(cd_lo, ab_lo),
                _mm_movelh_ps(ab_hi, cd_hi),
                _mm_movehl_ps(cd_hi, ab_hi),
            ];
            for (l, row) in rows.into_iter().enumerate() {
                _mm_storeu_ps(p.add(9 * l + at), row);
            }
        }
        let put = |l: usize, x: i32| *p.add(9 * l + 8) = f32::from_bits(x as u32);
        put(0, _mm_extract_ps::<0>(e[8]));
        put(1, _mm_extract_ps::<1>(e[8]));
        put(2, _mm_extract_ps::<2>(e[8]));
        put(3, _mm_extract_ps::<3>(e[8]));
    }
}

/// Lane l: axis a of `x[l]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn axis_lanes(x: &[DVec3; 4], a: usize) -> std::arch::x86_64::__m256d {
    std::arch::x86_64::_mm256_setr_pd(x[0][a], x[1][a], x[2][a], x[3][a])
}

/// Vector l of `axes` (lane l of each) to the three f64 at `to + stride l`.
///
/// # Safety
/// `to + stride l + a`, l < 4 and a < 3, are valid for an f64 write.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store_strided(to: *mut f64, stride: usize, [x, y, z]: [std::arch::x86_64::__m256d; 3]) {
    use std::arch::x86_64::*;
    // (x0 y0 x2 y2), (x1 y1 x3 y3): each particle's x and y as a pair; z alone.
    let (lo, hi) = (_mm256_unpacklo_pd(x, y), _mm256_unpackhi_pd(x, y));
    let (z01, z23) = (_mm256_castpd256_pd128(z), _mm256_extractf128_pd::<1>(z));
    // SAFETY: the caller's.
    unsafe {
        let at = |l: usize| to.add(stride * l);
        _mm_storeu_pd(at(0), _mm256_castpd256_pd128(lo));
        _mm_storeu_pd(at(1), _mm256_castpd256_pd128(hi));
        _mm_storeu_pd(at(2), _mm256_extractf128_pd::<1>(lo));
        _mm_storeu_pd(at(3), _mm256_extractf128_pd::<1>(hi));
        _mm_storel_pd(at(0).add(2), z01);
        _mm_storeh_pd(at(1).add(2), z01);
        _mm_storel_pd(at(2).add(2), z23);
        _mm_storeh_pd(at(3).add(2), z23);
    }
}

/// The stencil's sums of the values `g(p)` at `p = first + 4 i + step_y j + step_z k` (node
/// (i, j, k), or one component of it) with the weights `w` of each axis as lanes:
/// `Σ w g` and the first moments `Σ w g i`, `Σ w g j`, `Σ w g k` ([`gather_body`]'s sums axis
/// by axis, the offsets 0, 1, 2 as weights doubled). One particle's values a register
/// ([`gather_avx2`]) or one component of four particles' ([`transfer4_avx2`]): the same
/// products and fused multiply-adds in the same order either way. Rows by pointer steps (as
/// `first + j nx + k nx ny`, each row's index took products: 16 `imul` a particle, 463
/// instructions in the run's build against 435; transfers 1.03-1.06x); wrapping adds: the
/// step past the last row or layer is not read.
///
/// # Safety
/// The processor has AVX2 and FMA; `g` may be given each `p` of the stencil.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn separable_sums(
    first: *const f64,
    (step_y, step_z): (usize, usize),
    [wx, wy, wz]: [[std::arch::x86_64::__m256d; 3]; 3],
    g: impl Fn(*const f64) -> std::arch::x86_64::__m256d,
) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    // SAFETY (every block): the caller's.
    unsafe {
        let (mul, add, fma) = (_mm256_mul_pd, _mm256_add_pd, _mm256_fmadd_pd);
        let (wx2_2, wy2_2, wz2_2) = (add(wx[2], wx[2]), add(wy[2], wy[2]), add(wz[2], wz[2]));
        let zero = _mm256_setzero_pd();
        let (mut nv, mut c0, mut c1, mut c2) = (zero, zero, zero, zero);
        let mut layer = first;
        for (k, &wzk) in wz.iter().enumerate() {
            let (mut t, mut u, mut r) = (zero, zero, zero);
            let mut row = layer;
            for (j, &w) in wy.iter().enumerate() {
                let at = |i: usize| g(row.wrapping_add(4 * i));
                let sum = fma(at(2), wx[2], fma(at(1), wx[1], mul(at(0), wx[0])));
                let moment = fma(at(2), wx2_2, mul(at(1), wx[1]));
                (t, r) = if j == 0 {
                    (mul(sum, w), mul(moment, w))
                } else {
                    (fma(sum, w, t), fma(moment, w, r))
                };
                u = match j {
                    0 => u,
                    1 => mul(sum, w),
                    _ => fma(sum, wy2_2, u),
                };
                row = row.wrapping_add(step_y);
            }
            layer = layer.wrapping_add(step_z);
            nv = fma(t, wzk, nv);
            c0 = fma(r, wzk, c0);
            c1 = fma(u, wzk, c1);
            c2 = match k {
                0 => c2,
                1 => fma(t, wzk, c2),
                _ => fma(t, wz2_2, c2),
            };
        }
        [nv, c0, c1, c2]
    }
}

/// [`gather_body`] in AVX2 registers, one node a register: the same products and fused
/// multiply-adds in the same order, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn gather_avx2(grid: &[Node], x: DVec3, f: &Frame) -> (DVec3, DMat3) {
    use std::arch::x86_64::*;
    let st = Stencil::at_avx2(x, f.p.origin_m, f.inv_dx);
    let nodes = f.p.nodes();
    assert!(st.on(nodes) && grid.len() >= nodes[0] * nodes[1] * nodes[2]);
    let base = grid.as_ptr() as *const f64;
    let set = _mm256_set1_pd;
    // Written out: as a `map`, the closure could be a call.
    let lanes = |w: [f64; 3]| [set(w[0]), set(w[1]), set(w[2])];
    let w = [lanes(st.w[0]), lanes(st.w[1]), lanes(st.w[2])];
    let steps = (4 * f.nx, 4 * f.nx * f.ny);
    // SAFETY: the stencil's first node is on the grid (asserted above); each address is a
    // node of the stencil, and a Node is four f64 aligned to 32 bytes.
    let [nv, c0, c1, c2] = unsafe {
        let first = base.add(4 * st.row(0, 0, f.nx, f.ny));
        separable_sums(first, steps, w, |p| _mm256_load_pd(p))
    };
    let out = |v: __m256d| {
        let mut a = Node::default();
        // SAFETY: a Node is four f64 aligned to 32 bytes.
        unsafe { _mm256_store_pd(a.0.as_mut_ptr(), v) };
        a.momentum()
    };
    affine(out(nv), [out(c0), out(c1), out(c2)], st.f, f.inv_dx)
}

/// The velocity and affine field C at `x` from the grid velocities: the 3-vector sums of the
/// velocity lanes of each node's 4-wide vector (lane 3, the mass, is carried along and
/// dropped).
///
/// The stencil is a tensor product, so the sums go axis by axis: each row of three nodes
/// along x to `Σ_i w_i g` and `Σ_i i w_i g`, the rows of a layer along y, then the layers
/// along z, in fused multiply-adds (the AVX2 build's transfer: about 13 instructions a row
/// as products and sums, 8 fused). With `x_i − x_p = dx (i − f)` per axis,
/// `Σ w g (i − f) = Σ w g i − f Σ w g`: the node offsets are the small integers 0, 1, 2
/// (weights doubled, no products), and `f` is taken once at the end ([`affine`]). Against
/// summing `w g (i − f)` node by node, the AVX2 build's transfer went from about 560
/// instructions a particle to about 450.
#[inline(always)]
fn gather_body(grid: &[Node], x: DVec3, f: &Frame) -> (DVec3, DMat3) {
    let st = Stencil::at(x, f.p.origin_m, f.inv_dx);
    let [wx, wy, wz] = st.w;
    let zero = Node::default();
    let (mut nv, mut c0, mut c1, mut c2) = (zero, zero, zero, zero);
    for (k, &wzk) in wz.iter().enumerate() {
        // Layer k: t = Σ_j w_j s_j, u = Σ_j j w_j s_j, r = Σ_j w_j m_j, with the row sums
        // s = Σ_i w_i g_i and moments m = Σ_i i w_i g_i.
        let (mut t, mut u, mut r) = (zero, zero, zero);
        for (j, &wyj) in wy.iter().enumerate() {
            let row = st.row(j, k, f.nx, f.ny);
            let g = |i: usize| grid[row + i];
            let sum = g(2).fma(wx[2], g(1).fma(wx[1], g(0).scale(wx[0])));
            let moment = g(2).fma(2.0 * wx[2], g(1).scale(wx[1]));
            (t, r) = if j == 0 {
                (sum.scale(wyj), moment.scale(wyj))
            } else {
                (sum.fma(wyj, t), moment.fma(wyj, r))
            };
            u = match j {
                0 => u,
                1 => sum.scale(wyj),
                _ => sum.fma(2.0 * wyj, u),
            };
        }
        nv = t.fma(wzk, nv);
        c0 = r.fma(wzk, c0);
        c1 = u.fma(wzk, c1);
        c2 = match k {
            0 => c2,
            1 => t.fma(wzk, c2),
            _ => t.fma(2.0 * wzk, c2),
        };
    }
    affine(
        nv.momentum(),
        [c0.momentum(), c1.momentum(), c2.momentum()],
        st.f,
        f.inv_dx,
    )
}

/// The gathered velocity `v = Σ w g` and `C = (4/dx²) Σ w g ⊗ (x_i − x_p)` from the sums
/// `moments[a] = Σ w g (i_a)` over the stencil's integer offsets along axis a and the
/// particle's offsets `f` (in cells) from the stencil's base node.
#[inline(always)]
fn affine(v: DVec3, moments: [DVec3; 3], f: [f64; 3], inv_dx: f64) -> (DVec3, DMat3) {
    let col = |a: usize| moments[a] - v * f[a];
    (v, DMat3::from_cols(col(0), col(1), col(2)) * (4.0 * inv_dx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_fastest_speed_is_the_fold_through_f64_max_nan_and_tails_included() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let plain = |v: &[DVec3]| v.iter().map(|v| v.length_squared()).fold(0.0, f64::max);
        for len in [0, 1, 3, 4, 5, 8, 255, 256] {
            for case in 0..4 {
                let mut v: Vec<DVec3> = (0..len)
                    .map(|_| DVec3::new(rng.random(), rng.random(), rng.random()) * 4.0 - 2.0)
                    .collect();
                if len > 0 && case > 0 {
                    // A NaN anywhere (the lanes and the tail); or the fastest, then a NaN four
                    // later (the same lane), which must not take the fastest's place.
                    let at = rng.random_range(0..len);
                    v[at] = DVec3::new(f64::NAN, 0.0, 0.0);
                    if case == 2 && at + 8 < len {
                        (v[at], v[at + 4]) = (DVec3::splat(9.0), v[at]);
                    }
                }
                if case == 3 {
                    v.iter_mut().for_each(|v| *v = DVec3::ZERO);
                }
                assert_eq!(
                    fastest2(&v).to_bits(),
                    plain(&v).to_bits(),
                    "len {len}, case {case}"
                );
            }
        }
    }

    /// A grid of `n`³ cells of size `dx` whose nodes hold random values in ±`g`, with its
    /// parameters, frame and block keys.
    fn cube_grid(
        rng: &mut ChaCha8Rng,
        n: usize,
        dx: f64,
        g: f64,
    ) -> (Vec<Node>, crate::mpm::Params, Frame, Keys) {
        let grid: Vec<Node> = (0..(n + 1).pow(3))
            .map(|_| Node(std::array::from_fn(|_| rng.random_range(-g..g))))
            .collect();
        let p = crate::mpm::Params::cube(n, dx);
        let f = Frame {
            p,
            nx: n + 1,
            ny: n + 1,
            inv_dx: 1.0 / dx,
        };
        (grid, p, f, Keys::new(&p))
    }

    /// The AVX2 transfer and the plain one give the same velocity, C, position and block
    /// key, bit for bit, and both report a particle moved off the grid.
    #[test]
    fn the_avx2_transfer_is_the_plain_one() {
        if !crate::math::has_avx2_fma() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (n, dx) = (12usize, 0.1);
        let (grid, p, f, keys) = cube_grid(&mut rng, n, dx, 1.0);
        let mut m =
            || DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
        let states: Vec<_> = (0..500).map(|_| m().x_axis * n as f64 * dx).collect();
        let mut keys_seen = std::collections::BTreeSet::new();
        for x in states {
            let x = x
                .abs()
                .clamp(DVec3::splat(2.0 * dx), DVec3::splat((n as f64 - 2.0) * dx));
            let [wide, plain] = [true, false].map(|wide| {
                let (mut x, mut v, mut c, mut key) = ([x], [DVec3::ZERO], [Mat3::ZERO], [0]);
                let state = [&mut x[..], &mut v[..]];
                let out = transfer_run(&grid, &f, &keys, 0.01, state, &mut c, &mut key, wide);
                assert_eq!(out.is_some(), crate::mpm::outside(&p, x[0]));
                let (x, v, c, key) = (x[0], v[0], c[0], key[0]);
                let bits = |m: Mat3| m.to_cols_array().map(f32::to_bits);
                let (x, v) = (
                    x.to_array().map(f64::to_bits),
                    v.to_array().map(f64::to_bits),
                );
                (x, v, bits(c), key)
            });
            assert_eq!(wide, plain);
            keys_seen.insert(plain.3);
        }
        assert!(keys_seen.len() > 10, "{keys_seen:?}");
    }

    /// The four-lane transfers of particles that share a stencil base ([`transfer4_avx2`])
    /// and the plain transfers give the same velocities, C, positions and block keys, bit for
    /// bit, in a run that mixes fours with a shared base, fours without and particles that
    /// move off the grid; and both report the same first particle off the grid.
    #[test]
    fn the_four_lane_transfer_is_the_plain_one() {
        if !crate::math::has_avx2_fma() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (n, dx) = (12usize, 0.1);
        let (grid, p, f, keys) = cube_grid(&mut rng, n, dx, 4.0);
        let (lo, hi) = (2.0 * dx, (n as f64 - 2.0) * dx);
        // Groups of four about one point: mostly within a cell of it (so sharing a base
        // where the offsets stay on one side of the cell's middle), some spread wider.
        let mut x = Vec::new();
        for g in 0..600 {
            let at = DVec3::from_array(std::array::from_fn(|_| rng.random_range(lo..hi)));
            let spread = if g % 5 == 0 { dx } else { 0.2 * dx };
            for _ in 0..4 {
                let d = DVec3::from_array(std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
                x.push((at + d * spread).clamp(DVec3::splat(lo), DVec3::splat(hi)));
            }
        }
        let base = |x: DVec3| Stencil::at(x, p.origin_m, 1.0 / dx).base;
        let shared = x
            .chunks(4)
            .filter(|q| q.iter().all(|&y| base(y) == base(q[0])))
            .count();
        assert!(shared > 200 && shared < 590, "{shared} fours share a base");
        let [wide, plain] = [true, false].map(|wide| {
            let (mut x, mut v, mut c) = (
                x.clone(),
                vec![DVec3::ZERO; x.len()],
                vec![Mat3::ZERO; x.len()],
            );
            let mut key = vec![0; x.len()];
            let state = [&mut x[..], &mut v[..]];
            let first = transfer_run(&grid, &f, &keys, 0.01, state, &mut c, &mut key, wide);
            let bits = |v: DVec3| v.to_array().map(f64::to_bits);
            let out: Vec<_> = (0..x.len())
                .map(|i| {
                    (
                        bits(x[i]),
                        bits(v[i]),
                        c[i].to_cols_array().map(f32::to_bits),
                        key[i],
                    )
                })
                .collect();
            let off = x.iter().position(|&y| crate::mpm::outside(&p, y));
            assert_eq!(first, off);
            (first, out)
        });
        // Some fours with a shared base have a particle that moves off the grid.
        let leaves = |i: usize| {
            let x = plain.1[i].0.map(f64::from_bits);
            crate::mpm::outside(&p, DVec3::from_array(x))
        };
        let off_in_shared = (0..x.len() / 4)
            .filter(|&q| (0..4).all(|l| base(x[4 * q + l]) == base(x[4 * q])))
            .filter(|&q| (0..4).any(|l| leaves(4 * q + l)))
            .count();
        assert!(
            off_in_shared > 0,
            "no four with a shared base leaves the grid"
        );
        assert_eq!(wide, plain);
    }
}
