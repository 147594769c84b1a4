//! Eigen-decompositions of symmetric 3×3 matrices several at a time, for the MPM's
//! constitutive update (docs/DESIGN.md, "The MPM"): [`sym_eigen_f4`] on four matrices' lanes,
//! [`sym_eigen_lanes`] on four matrices, and the Jacobi sweeps for lanes of either precision
//! ([`sym_eigen_near_diagonal`]). The method is [`crate::math::sym_eigen_from`]'s, cyclic Jacobi
//! (Golub & Van Loan §8.5.2), each lane's rotations its own, so each lane gives the bits a
//! lone solve of its matrix would (tested against it here).

use glam::DMat3;

use super::lanes;
use crate::math::has_avx2;

/// Matrices per call of [`sym_eigen_lanes`].
pub const EIGEN_LANES: usize = 4;

/// [`sym_eigen_from`](crate::math::sym_eigen_from) for [`EIGEN_LANES`] matrices at once, each with its own start basis:
/// [`sym_eigen_f4`] on the matrices' lanes (AVX2 where the processor has it), each lane's
/// result the bits [`sym_eigen_f4`] gives it.
pub fn sym_eigen_lanes(
    m: &[DMat3; EIGEN_LANES],
    start: &[DMat3; EIGEN_LANES],
    tolerance: f64,
) -> [([f64; 3], DMat3); EIGEN_LANES] {
    #[inline(always)]
    fn body(m: &[DMat3; 4], start: &[DMat3; 4], tolerance: f64) -> [([f64; 3], DMat3); 4] {
        let (w, v) = sym_eigen_f4(&lanes::lanes_of(m), &lanes::lanes_of(start), tolerance);
        let mut out = [([0.0; 3], DMat3::ZERO); 4];
        for (l, out) in out.iter_mut().enumerate() {
            *out = ([w[0].0[l], w[1].0[l], w[2].0[l]], lanes::lane(&v, l));
        }
        out
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        #[target_feature(enable = "avx2")]
        fn avx2(m: &[DMat3; 4], start: &[DMat3; 4], tolerance: f64) -> [([f64; 3], DMat3); 4] {
            body(m, start, tolerance)
        }
        // SAFETY: the processor has AVX2.
        return unsafe { avx2(m, start, tolerance) };
    }
    body(m, start, tolerance)
}

/// The eigen-decompositions of four symmetric matrices `m` (lanes, only the upper triangle
/// read) started from the orthonormal bases `start`: the values ascending (ties in index
/// order, as [`ascending`](crate::math::ascending)) and the vectors as columns of a proper rotation, as
/// [`sym_eigen_from`](crate::math::sym_eigen_from).
///
/// Cyclic Jacobi is a chain of dependent square roots and divisions: one matrix alone keeps
/// the processor waiting on each. Here the lanes go through the same rotations side by side,
/// a lane that has converged taking the identity rotation, so each lane's result does not
/// depend on the others. Everything is lane arithmetic, `startᵀ m start` and `start Q` and
/// the sort included (one matrix at a time, these took more than the rotations). The rotation
/// is Golub & Van Loan's symmetric Schur pair (8.5.2) ([`rotation`]).
///
/// The first [`SIDE_BY_SIDE_SWEEPS`] sweeps find their three rotations side by side, all
/// from the matrix the sweep starts with, and apply them in turn (the second and third as
/// full two-sided products, since what they were found for has moved): three independent
/// chains of roots and divisions instead of one three times as long. From a warm start the
/// matrix is nearly diagonal and what a rotation moves in another pair's entries is a
/// product of two off-diagonal entries, so these sweeps still converge quadratically. From a
/// far start (or with repeated values, where a rotation can be large) they converge slower,
/// so later sweeps are cyclic, each rotation found from the matrix the one before left. In
/// the 64³ bench column (100 steps, four side-by-side sweeps), groups of four needing a
/// third sweep went from 1 in 10,000 to 1 in 330, and the constitutive timer fell about 13%.
///
/// A lane stops when the sum of its off-diagonal magnitudes is at most `tolerance` times
/// its largest entry ([`sym_eigen_from`](crate::math::sym_eigen_from) uses [`EIGEN_TOLERANCE`](crate::math::EIGEN_TOLERANCE)): the stopping rule is the
/// same whichever sweeps ran. Inline it into a kernel's target-feature build.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over the 3x3 entries read best here
pub fn sym_eigen_f4(m: &lanes::M3, start: &lanes::M3, tolerance: f64) -> (lanes::V3, lanes::M3) {
    use lanes::{F4, M3};
    let s = lanes::mul(&lanes::mul(&lanes::transpose(start), m), start);
    let (mut d, qm) = sym_eigen_near_diagonal(&s, tolerance, F4::splat(0.0));
    // The vectors in the start frame's axes, then values and columns sorted together: the
    // compare-and-swaps of `ascending`, as selects.
    let mut v: M3 = lanes::mul(start, &qm);
    sort_pair_f4::<0, 1>(&mut d, &mut v);
    sort_pair_f4::<1, 2>(&mut d, &mut v);
    sort_pair_f4::<0, 1>(&mut d, &mut v);
    // A proper rotation (glam's determinant, x · (y × z)).
    let flip = lanes::dot(v[0], lanes::cross(v[1], v[2])).lt(F4::splat(0.0));
    for r in 0..3 {
        v[2][r] = F4::select(flip, -v[2][r], v[2][r]);
    }
    (d, v)
}

/// The Jacobi sweeps of [`sym_eigen_f4`] on the lanes of `s` (only the upper triangle
/// read), from the identity: the values in the order of the diagonal they come from
/// (unsorted) and the vectors as the columns of `Q`, a product of plane rotations (so a
/// proper rotation), `s = Q diag(values) Qᵀ`. For lanes of any precision ([`lanes::Lane`]):
/// the entries' magnitudes must keep their squares normal (with f32, normalise `s` first).
/// A lane stops when the sum of its off-diagonal magnitudes is at most `tolerance` times
/// its largest entry, or at most `floor` (lane by lane: what is small enough whatever the
/// matrix's own size, so that a matrix of round-off is not diagonalised to its own digits).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over the 3x3 entries read best here
pub fn sym_eigen_near_diagonal<T: lanes::Lane>(
    s: &lanes::M3<T>,
    tolerance: f64,
    floor: T,
) -> (lanes::V3<T>, lanes::M3<T>) {
    // a[i][j] (only i <= j used), q[i][j].
    let zero = T::splat(0.0);
    let mut a = [[zero; 3]; 3];
    let mut q = [[zero; 3]; 3];
    let mut scale = zero;
    for i in 0..3 {
        for j in i..3 {
            a[i][j] = s[j][i];
            scale = scale.max(a[i][j].abs());
        }
        q[i][i] = T::splat(1.0);
    }
    let limit = (scale * tolerance).max(floor);
    for sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let done = off.le(limit);
        if T::none(!done) {
            break;
        }
        if sweep < SIDE_BY_SIDE_SWEEPS {
            let r01 = rotation::<T, 0, 1>(&a, done);
            let r02 = rotation::<T, 0, 2>(&a, done);
            let r12 = rotation::<T, 1, 2>(&a, done);
            turn::<T, 0, 1, 2>(&mut a, &mut q, r01, true);
            turn::<T, 0, 2, 1>(&mut a, &mut q, r02, false);
            turn::<T, 1, 2, 0>(&mut a, &mut q, r12, false);
        } else {
            for_each_pair(&mut a, &mut q, done);
        }
    }
    let mut qm = [[zero; 3]; 3];
    for k in 0..3 {
        for i in 0..3 {
            qm[k][i] = q[i][k];
        }
    }
    ([a[0][0], a[1][1], a[2][2]], qm)
}

// The rotations and the compare-and-swaps take their axes as constants: as loops over
// index tuples the compiler kept them loops, the lanes in stack memory at run-time indices.

/// Sweeps of [`sym_eigen_f4`] whose three rotations are found side by side (warm starts
/// converge in one or two).
const SIDE_BY_SIDE_SWEEPS: usize = 3;

/// One cyclic sweep: each rotation found from the matrix the one before it left.
#[inline(always)]
fn for_each_pair<T: lanes::Lane>(a: &mut [[T; 3]; 3], q: &mut [[T; 3]; 3], done: T::Mask) {
    let r = rotation::<T, 0, 1>(a, done);
    turn::<T, 0, 1, 2>(a, q, r, true);
    let r = rotation::<T, 0, 2>(a, done);
    turn::<T, 0, 2, 1>(a, q, r, true);
    let r = rotation::<T, 1, 2>(a, done);
    turn::<T, 1, 2, 0>(a, q, r, true);
}

/// A plane rotation of [`sym_eigen_f4`]: cosine, sine, and `t a_pr` (t = s / c).
#[derive(Clone, Copy)]
struct Rotation<T: lanes::Lane> {
    c: T,
    s: T,
    t_apr: T,
    skip: T::Mask,
}

/// The Jacobi rotation in the (P, R) plane that zeroes `a[P][R]` (the identity on lanes
/// `done` or with `a[P][R]` below [`lanes::Lane::TINY`]): Golub & Van Loan's
/// `t = sgn θ / (|θ| + √(θ² + 1))`, `θ = Δ / 2b` (Δ = a_rr − a_pp, b = a_pr), written without
/// θ so that the chain of dependent square roots and divisions is two roots and one
/// division, not two and three: with `h = √(Δ² + 4b²)` and `D = |Δ| + h`, `t = 2b sgn Δ / D`,
/// `1 + t² = 2hD / D²`, so `c = D k`, `s = 2b sgn Δ k` with `k = 1 / √(2hD)`, and
/// `t b = 2b² sgn Δ / D = h s² sgn Δ` (no division of its own). Unlike θ, the squares need
/// the entries' magnitudes between about 1e-150 and 1e150 in f64 (the MPM's `F_Eᵀ F_E` is
/// near the identity), 1e-18 and 1e18 in f32.
#[inline(always)]
fn rotation<T: lanes::Lane, const P: usize, const R: usize>(
    a: &[[T; 3]; 3],
    done: T::Mask,
) -> Rotation<T> {
    let (zero, one) = (T::splat(0.0), T::splat(1.0));
    let (delta, b) = (a[R][R] - a[P][P], a[P][R]);
    let h = (delta * delta + b * b * 4.0).sqrt();
    let d = delta.abs() + h;
    let k = T::splat(1.0) / (h * d * 2.0).sqrt();
    let sign = delta.signum();
    let skip = T::or(done, b.abs().le(T::splat(T::TINY)));
    let s = T::select(skip, zero, b * 2.0 * sign * k);
    Rotation {
        c: T::select(skip, one, d * k),
        s,
        t_apr: T::select(skip, zero, h * s * s * sign),
        skip,
    }
}

/// `a ← Jᵀ a J`, `q ← q J` for the rotation `r` in the (P, R) plane (K the third axis).
/// `exact`: `r` was found from this `a`, so it zeroes `a[P][R]` and the diagonal moves by
/// `∓ t a_pr`; otherwise (a rotation found side by side with others, from the matrix before
/// them) the full two-sided product.
#[inline(always)]
fn turn<T: lanes::Lane, const P: usize, const R: usize, const K: usize>(
    a: &mut [[T; 3]; 3],
    q: &mut [[T; 3]; 3],
    r: Rotation<T>,
    exact: bool,
) {
    let Rotation { c, s, t_apr, skip } = r;
    // a[min][max] of the pairs (P, K) and (R, K).
    let (pk, rk) = ((P.min(K), P.max(K)), (R.min(K), R.max(K)));
    let (app, arr, apr) = (a[P][P], a[R][R], a[P][R]);
    if exact {
        a[P][P] = app - t_apr;
        a[R][R] = arr + t_apr;
        a[P][R] = T::select(skip, apr, T::splat(0.0));
    } else {
        let (cc, ss, cs) = (c * c, s * s, c * s);
        a[P][P] = cc * app - cs * apr * 2.0 + ss * arr;
        a[R][R] = ss * app + cs * apr * 2.0 + cc * arr;
        a[P][R] = cs * (app - arr) + (cc - ss) * apr;
    }
    let (akp, akr) = (a[pk.0][pk.1], a[rk.0][rk.1]);
    a[pk.0][pk.1] = c * akp - s * akr;
    a[rk.0][rk.1] = s * akp + c * akr;
    for row in q.iter_mut() {
        let (qp, qr) = (row[P], row[R]);
        row[P] = c * qp - s * qr;
        row[R] = s * qp + c * qr;
    }
}

/// [`ascending`](crate::math::ascending)'s compare-and-swap of values X and Y (X < Y), with the columns of `v`.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // r indexes two columns
fn sort_pair_f4<const X: usize, const Y: usize>(d: &mut lanes::V3, v: &mut lanes::M3) {
    use lanes::F4;
    let swap = d[Y].total_lt(d[X]);
    let (dx, dy) = (d[X], d[Y]);
    d[X] = F4::select(swap, dy, dx);
    d[Y] = F4::select(swap, dx, dy);
    for r in 0..3 {
        let (vx, vy) = (v[X][r], v[Y][r]);
        v[X][r] = F4::select(swap, vy, vx);
        v[Y][r] = F4::select(swap, vx, vy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{EIGEN_TOLERANCE, ascending, frobenius, sym_eigen_from};
    use glam::DVec3;

    /// The lanes' compare-and-swaps put values and columns in [`ascending`](crate::math::ascending)'s order, ties,
    /// signed zeros and NaN included, each lane on its own.
    #[test]
    fn the_lane_sort_is_ascending() {
        use lanes::{F4, M3};
        let values = [-1.0, 0.0, -0.0, 1.0, f64::NAN, -f64::NAN, f64::INFINITY];
        let mut triples = Vec::new();
        for &a in &values {
            for &b in &values {
                for &c in &values {
                    triples.push([a, b, c]);
                }
            }
        }
        for chunk in triples.chunks(4) {
            let lane = |l: usize| chunk[l % chunk.len()];
            let mut d = [0, 1, 2].map(|k| F4::from_fn(|l| lane(l)[k]));
            // Column k holds k + 10 l in every entry, to tell the columns apart.
            let mut v: M3 = [0, 1, 2].map(|k| [F4::from_fn(|l| (k + 10 * l) as f64); 3]);
            sort_pair_f4::<0, 1>(&mut d, &mut v);
            sort_pair_f4::<1, 2>(&mut d, &mut v);
            sort_pair_f4::<0, 1>(&mut d, &mut v);
            for l in 0..4 {
                let order = ascending(lane(l));
                for k in 0..3 {
                    assert_eq!(d[k].0[l].to_bits(), lane(l)[order[k]].to_bits());
                    for entry in &v[k] {
                        assert_eq!(entry.0[l], (order[k] + 10 * l) as f64, "{:?}", lane(l));
                    }
                }
            }
        }
    }

    #[test]
    fn the_lanes_solve_each_matrix_as_alone() {
        // Random symmetric matrices, some near a multiple of the identity (the MPM's
        // stretches), some with a repeated value, each with a start basis near or far.
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for round in 0..50 {
            let mut m = [DMat3::ZERO; EIGEN_LANES];
            let mut start = [DMat3::IDENTITY; EIGEN_LANES];
            for l in 0..EIGEN_LANES {
                let r = glam::DQuat::from_scaled_axis(DVec3::new(next(), next(), next()));
                let size = if (round + l) % 3 == 0 { 1e-4 } else { 1.0 };
                let mut d = DVec3::new(next(), next(), next()) * size + DVec3::ONE;
                if (round + l) % 5 == 0 {
                    d.y = d.x;
                }
                let rm = DMat3::from_quat(r);
                m[l] = rm * DMat3::from_diagonal(d) * rm.transpose();
                if l % 2 == 0 {
                    let near =
                        glam::DQuat::from_scaled_axis(DVec3::new(next(), next(), next()) * 1e-3);
                    start[l] = DMat3::from_quat(near * r);
                }
            }
            let got = sym_eigen_lanes(&m, &start, EIGEN_TOLERANCE);
            for l in 0..EIGEN_LANES {
                let (w, q) = got[l];
                let (w0, _) = sym_eigen_from(m[l], start[l]);
                for k in 0..3 {
                    assert!((w[k] - w0[k]).abs() < 1e-14, "{round} {l}: {w:?} {w0:?}");
                }
                assert!((q.determinant() - 1.0).abs() < 1e-12);
                let back = q * DMat3::from_diagonal(DVec3::from_array(w)) * q.transpose();
                assert!(frobenius(back - m[l]) < 1e-14, "{round} {l}");
            }
        }
    }
}
