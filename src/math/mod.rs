//! Small tensor helpers on glam `f64` types.
//!
//! Owns the linear algebra every stage shares: outer products, symmetric parts and the
//! eigen-decomposition of symmetric 3x3 matrices (cyclic Jacobi, accurate to round-off for
//! the well-conditioned tensors we meet: inertia, stress, stretch), and the run-time choice of
//! vector builds ([`has_avx2`], capped by `SANDHOM_SIMD`: [`SIMD_VAR`]) the DEM's and the
//! MPM's lane kernels share. The lanes themselves and the eigen-solves four at a time are the
//! MPM's fast machinery (`mpm::fast`).

use std::sync::atomic::{AtomicU8, Ordering};

use glam::{DMat3, DVec3};

/// Outer product `a ⊗ b` (the matrix whose (i, j) entry is `a_i b_j`).
pub fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Symmetric part `(m + mᵀ) / 2`.
pub fn sym(m: DMat3) -> DMat3 {
    (m + m.transpose()) * 0.5
}

/// Frobenius norm `sqrt(m : m)`.
pub fn frobenius(m: DMat3) -> f64 {
    (m.x_axis.length_squared() + m.y_axis.length_squared() + m.z_axis.length_squared()).sqrt()
}

/// Eigen-decomposition of a symmetric matrix: `m = Q diag(values) Qᵀ`.
///
/// Values are sorted in ascending order; column `k` of `Q` is the unit eigenvector of
/// `values[k]`, and `Q` is a proper rotation (det +1). Only the upper triangle of `m` is read.
pub fn sym_eigen(m: DMat3) -> ([f64; 3], DMat3) {
    sym_eigen_from(m, DMat3::IDENTITY)
}

/// [`sym_eigen`] started from the orthonormal basis `start` (columns): the Jacobi sweeps
/// run on `startᵀ m start`, so a basis close to the eigenvectors (last step's, in a
/// time-stepping loop) leaves only a sweep or two to do.
pub fn sym_eigen_from(m: DMat3, start: DMat3) -> ([f64; 3], DMat3) {
    let s = if start == DMat3::IDENTITY {
        m
    } else {
        start.transpose() * m * start
    };
    let mut a = [[0.0f64; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            let (r, c) = if i <= j { (i, j) } else { (j, i) };
            *v = s.col(c)[r];
        }
    }
    let mut q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale = a.iter().flatten().fold(0.0f64, |s, v| s.max(v.abs()));
    if scale > 0.0 {
        for _sweep in 0..50 {
            let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
            if off <= EIGEN_TOLERANCE * scale {
                break;
            }
            for (p, r) in [(0, 1), (0, 2), (1, 2)] {
                if a[p][r].abs() <= 1e-300 {
                    continue;
                }
                // Rotation in the (p, r) plane that zeroes a[p][r] (Golub & Van Loan 8.5.2).
                let theta = (a[r][r] - a[p][p]) / (2.0 * a[p][r]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akr) = (row[p], row[r]);
                    row[p] = c * akp - s * akr;
                    row[r] = s * akp + c * akr;
                }
                let (row_p, row_r) = (a[p], a[r]);
                a[p] = std::array::from_fn(|k| c * row_p[k] - s * row_r[k]);
                a[r] = std::array::from_fn(|k| s * row_p[k] + c * row_r[k]);
                for row in q.iter_mut() {
                    let qp = row[p];
                    let qr = row[r];
                    row[p] = c * qp - s * qr;
                    row[r] = s * qp + c * qr;
                }
            }
        }
    }
    let order = ascending([a[0][0], a[1][1], a[2][2]]);
    let values = order.map(|k| a[k][k]);
    let col = |k: usize| DVec3::new(q[0][k], q[1][k], q[2][k]);
    let mut vectors = start * DMat3::from_cols(col(order[0]), col(order[1]), col(order[2]));
    if vectors.determinant() < 0.0 {
        vectors.z_axis = -vectors.z_axis;
    }
    (values, vectors)
}

/// The stopping rule of the eigen-solves: the off-diagonal magnitudes sum to at most this
/// times the largest entry (below f64's round-off: the solve runs until nothing is left).
pub const EIGEN_TOLERANCE: f64 = 1e-17;

/// The indices of `d` in ascending order (`total_cmp`, ties in index order): the order a
/// stable `sort_by` gives, in three compare-and-swaps without a branch (a slice sort is a
/// call and a loop, once a particle and step in the MPM's eigen-solves).
#[inline(always)]
pub fn ascending(d: [f64; 3]) -> [usize; 3] {
    // `total_cmp`'s key (the bits, with the magnitude flipped for negatives) next to the
    // index, so each compare-and-swap is two selects.
    let key = |x: f64| {
        let b = x.to_bits() as i64;
        b ^ ((((b >> 63) as u64) >> 1) as i64)
    };
    let mut o = [(key(d[0]), 0usize), (key(d[1]), 1), (key(d[2]), 2)];
    for (a, b) in [(0, 1), (1, 2), (0, 1)] {
        let (x, y) = (o[a], o[b]);
        let swap = y.0 < x.0;
        o[a] = if swap { y } else { x };
        o[b] = if swap { x } else { y };
    }
    o.map(|(_, i)| i)
}

/// The matrix as rows of plain arrays, row-major (for JSON and CSV output).
pub fn rows(m: DMat3) -> [[f64; 3]; 3] {
    let r = m.transpose();
    [
        r.x_axis.to_array(),
        r.y_axis.to_array(),
        r.z_axis.to_array(),
    ]
}

/// The vector builds a process may take, in order: `Plain` (no AVX2), `Avx2` (AVX2 with
/// FMA), `Avx512` (the AVX2 kernels built a second time with AVX-512VL's 32 registers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Simd {
    Plain,
    Avx2,
    Avx512,
}

impl Simd {
    pub fn name(self) -> &'static str {
        match self {
            Self::Plain => "plain",
            Self::Avx2 => "avx2",
            Self::Avx512 => "avx512",
        }
    }
}

/// The environment variable that caps the vector builds (`plain`, `avx2` or `avx512`): the
/// kernels take the best build the processor has, but none above this. `plain` runs every
/// fast path's plain twin, which CI tests so that it is run, not only compiled.
pub const SIMD_VAR: &str = "SANDHOM_SIMD";

/// The cap [`SIMD_VAR`] asks for: `None` where it is unset or empty, an error naming the
/// variable and the value where it is not one of the three.
pub fn simd_from_env() -> Result<Option<Simd>, String> {
    let Ok(v) = std::env::var(SIMD_VAR) else {
        return Ok(None);
    };
    match v.trim() {
        "" => Ok(None),
        "plain" => Ok(Some(Simd::Plain)),
        "avx2" => Ok(Some(Simd::Avx2)),
        "avx512" => Ok(Some(Simd::Avx512)),
        other => Err(format!(
            "{SIMD_VAR}={other:?}: expected plain, avx2 or avx512 (or unset: the best the \
             processor has)"
        )),
    }
}

/// What the kernels may take, worked out once from the processor and [`SIMD_VAR`]'s cap: a
/// mask of [`HAVE_AVX2`], [`HAVE_FMA`] and [`HAVE_AVX512VL`], with [`KNOWN`] once read (0:
/// not yet). One load and a test where a kernel chooses its build. A value of the variable
/// that is not one of the three caps nothing here; the binary refuses it before it runs
/// anything.
static BUILDS: AtomicU8 = AtomicU8::new(0);
const KNOWN: u8 = 1;
const HAVE_AVX2: u8 = 2;
const HAVE_FMA: u8 = 4;
const HAVE_AVX512VL: u8 = 8;

#[inline]
fn builds() -> u8 {
    match BUILDS.load(Ordering::Relaxed) {
        0 => read_builds(),
        m => m,
    }
}

#[cold]
fn read_builds() -> u8 {
    let cap = simd_from_env().ok().flatten().unwrap_or(Simd::Avx512);
    let mut m = KNOWN;
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        if cap >= Simd::Avx2 && avx2 {
            m |= HAVE_AVX2;
            if std::arch::is_x86_feature_detected!("fma") {
                m |= HAVE_FMA;
            }
        }
        if cap >= Simd::Avx512
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
        {
            m |= HAVE_AVX512VL;
        }
    }
    let _ = cap;
    BUILDS.store(m, Ordering::Relaxed);
    m
}

/// Whether to take the AVX2 build of a vector kernel: the processor has AVX2 and
/// [`SIMD_VAR`] allows it. Kernels are straight-line loops over fixed-size arrays, written
/// once as an `#[inline(always)]` body and compiled twice — plain, and inside a
/// `#[target_feature(enable = "avx2")]` function — since a closure handed to a generic
/// target-feature wrapper is not inlined into it (it ran in SSE2).
#[inline]
pub fn has_avx2() -> bool {
    builds() & HAVE_AVX2 != 0
}

/// Whether the processor has AVX-512F and AVX-512VL (and [`SIMD_VAR`] allows them), with which
/// the MPM's AVX2 kernels (the constitutive lanes, the P2G scatter) are built a second time:
/// the same 256-bit instructions, the same bits, but 32 vector registers instead of 16
/// (AVX-512VL encodes ymm16–31), so that their lanes stay in registers. False off x86-64.
#[inline]
pub fn has_avx512vl() -> bool {
    builds() & HAVE_AVX512VL != 0
}

/// Which of the MPM's vector builds this process runs: [`Simd::Avx512`] (the constitutive
/// kernel sixteen lanes at a time, P2G's fours; [`has_avx512vl`]), [`Simd::Avx2`] (eight
/// lanes, one particle at a time in P2G; [`has_avx2_fma`]) or [`Simd::Plain`] (neither: the
/// transfers' plain builds). The speed differs from build to build, and so do the last
/// digits of a run's results (P2G's order of summation, `mpm::fast::p2g`).
pub fn mpm_simd() -> Simd {
    match (has_avx2_fma(), has_avx512vl()) {
        (true, true) => Simd::Avx512,
        (true, false) => Simd::Avx2,
        (false, _) => Simd::Plain,
    }
}

/// [`mpm_simd`]'s name: the bench line and a scene's summary.json say which ran
/// (`vector_build`).
pub fn mpm_vector_build() -> &'static str {
    mpm_simd().name()
}

/// Whether the processor has AVX2 and FMA (fused multiply-adds), which the MPM transfers'
/// wide builds use, and [`SIMD_VAR`] allows AVX2; false off x86-64.
#[inline]
pub fn has_avx2_fma() -> bool {
    builds() & (HAVE_AVX2 | HAVE_FMA) == HAVE_AVX2 | HAVE_FMA
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`ascending`] is the order of a stable sort, ties, signed zeros and NaN included.
    #[test]
    fn ascending_is_the_stable_sort_order() {
        let values = [
            -1.0,
            0.0,
            -0.0,
            1.0,
            2.0,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
        ];
        for &a in &values {
            for &b in &values {
                for &c in &values {
                    let d = [a, b, c];
                    let mut order = [0usize, 1, 2];
                    order.sort_by(|&i, &j| d[i].total_cmp(&d[j]));
                    assert_eq!(ascending(d), order, "{d:?}");
                }
            }
        }
    }

    #[test]
    fn a_warm_started_eigen_solve_finds_the_same_decomposition() {
        let m = DMat3::from_cols(
            DVec3::new(1.0 - 1e-4, 3e-6, -2e-6),
            DVec3::new(3e-6, 1.0 - 2e-4, 5e-6),
            DVec3::new(-2e-6, 5e-6, 1.0 - 1.5e-4),
        );
        let (w0, _) = sym_eigen(m);
        let start = DMat3::from_quat(glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0));
        let (w, q) = sym_eigen_from(m, start);
        for k in 0..3 {
            assert!((w[k] - w0[k]).abs() < 1e-15, "{w:?} vs {w0:?}");
            let v = q.col(k);
            assert!((m * v - v * w[k]).length() < 1e-15, "column {k}");
        }
        assert!((q.determinant() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn eigen_reconstructs_a_symmetric_matrix() {
        let m = DMat3::from_cols(
            DVec3::new(4.0, 1.0, -2.0),
            DVec3::new(1.0, 3.0, 0.5),
            DVec3::new(-2.0, 0.5, 7.0),
        );
        let (w, q) = sym_eigen(m);
        assert!(w[0] <= w[1] && w[1] <= w[2]);
        let back = q * DMat3::from_diagonal(DVec3::from_array(w)) * q.transpose();
        assert!(frobenius(back - m) < 1e-13 * frobenius(m));
        assert!(frobenius(q.transpose() * q - DMat3::IDENTITY) < 1e-14);
        assert!((q.determinant() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn eigen_of_diagonal_and_degenerate_matrices() {
        let (w, _) = sym_eigen(DMat3::from_diagonal(DVec3::new(3.0, 1.0, 2.0)));
        assert_eq!(w, [1.0, 2.0, 3.0]);
        let (w, q) = sym_eigen(DMat3::IDENTITY * 5.0);
        assert_eq!(w, [5.0; 3]);
        assert!(frobenius(q - DMat3::IDENTITY) < 1e-15);
        let (w, _) = sym_eigen(DMat3::ZERO);
        assert_eq!(w, [0.0; 3]);
    }

    #[test]
    fn rows_are_row_major() {
        let m = DMat3::from_cols(DVec3::X, DVec3::new(2.0, 0.0, 0.0), DVec3::ZERO);
        assert_eq!(rows(m)[0], [1.0, 2.0, 0.0]);
    }
}
