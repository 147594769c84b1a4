//! The AVX-512 forms of [`super::F8`] and [`super::D4`]: sixteen f32 lanes ([`F16`]) and
//! eight f64 lanes ([`D8`]), each one 512-bit register, with masks in mask registers
//! ([`M16`], [`MD8`]). The same IEEE operations lane by lane as the AVX2 types (no fused
//! multiply-adds), so a kernel written once for both gives each lane the same bits; the
//! constitutive kernel runs sixteen particles on them (`mpm::fast::constitutive`), where a
//! processor that splits 512-bit work into two 256-bit halves (AMD Zen 4) still takes one
//! instruction for the two.
//!
//! Only AVX-512F intrinsics (the f32 bit operations through the integer ones, which need
//! no AVX-512DQ); only inlined into a function built with that feature, whose callers check
//! for it (`crate::math::has_avx512vl`).

use super::{D4, Lane, MD4};
use std::arch::x86_64::*;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// Sixteen f32 lanes (one AVX-512 register).
#[derive(Clone, Copy)]
#[repr(transparent)]
pub struct F16(__m512);

/// A lane mask of [`F16`]: lane l in bit l.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct M16(__mmask16);

/// Eight f64 lanes (one AVX-512 register).
#[derive(Clone, Copy)]
#[repr(transparent)]
pub struct D8(__m512d);

/// A lane mask of [`D8`]: lane l in bit l.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct MD8(__mmask8);

// SAFETY (every `unsafe` block below): the intrinsics need AVX-512F, which the callers
// guarantee (module doc).

impl Default for F16 {
    #[inline(always)]
    fn default() -> F16 {
        F16::splat(0.0)
    }
}
impl Default for D8 {
    #[inline(always)]
    fn default() -> D8 {
        D8::splat(0.0)
    }
}
impl std::fmt::Debug for F16 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.to_array().fmt(f)
    }
}
impl std::fmt::Debug for D8 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.to_array().fmt(f)
    }
}
impl std::fmt::Debug for M16 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016b}", self.0)
    }
}
impl std::fmt::Debug for MD8 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:08b}", self.0)
    }
}

vector_op!(F16, Add, add, _mm512_add_ps);
vector_op!(F16, Sub, sub, _mm512_sub_ps);
vector_op!(F16, Mul, mul, _mm512_mul_ps);
vector_op!(F16, Div, div, _mm512_div_ps);
vector_op!(D8, Add, add, _mm512_add_pd);
vector_op!(D8, Sub, sub, _mm512_sub_pd);
vector_op!(D8, Mul, mul, _mm512_mul_pd);
vector_op!(D8, Div, div, _mm512_div_pd);

/// The mask operations of `$mask` (bits of `$bits`, `$n` lanes).
macro_rules! mask {
    ($mask:ident, $bits:ty) => {
        impl std::ops::Not for $mask {
            type Output = $mask;
            #[inline(always)]
            fn not(self) -> $mask {
                $mask(!self.0)
            }
        }
        impl $mask {
            #[inline(always)]
            pub fn and(self, o: $mask) -> $mask {
                $mask(self.0 & o.0)
            }
            #[inline(always)]
            pub fn or(self, o: $mask) -> $mask {
                $mask(self.0 | o.0)
            }
            #[inline(always)]
            pub fn none(self) -> bool {
                self.0 == 0
            }
            #[inline(always)]
            pub fn any(self) -> bool {
                self.0 != 0
            }
            /// Lane `l`'s value.
            #[inline(always)]
            pub fn lane(self, l: usize) -> bool {
                (self.0 >> l) & 1 != 0
            }
            /// The lanes as bits (lane l in bit l).
            #[inline(always)]
            pub fn bits(self) -> $bits {
                self.0
            }
            /// `if m { a } else { b }`, lane by lane.
            #[inline(always)]
            pub fn select(m: $mask, a: $mask, b: $mask) -> $mask {
                $mask((m.0 & a.0) | (!m.0 & b.0))
            }
        }
    };
}
mask!(M16, u16);
mask!(MD8, u8);

impl M16 {
    /// Lanes 0–7.
    #[inline(always)]
    pub fn low(self) -> MD8 {
        MD8(self.0 as u8)
    }
    /// Lanes 8–15.
    #[inline(always)]
    pub fn high(self) -> MD8 {
        MD8((self.0 >> 8) as u8)
    }
    /// Lanes 0–7 from `lo`, 8–15 from `hi`.
    #[inline(always)]
    pub fn join(lo: MD8, hi: MD8) -> M16 {
        M16(lo.0 as u16 | (hi.0 as u16) << 8)
    }
    /// Each half of eight lanes all true if all its lanes are, else all false: what a
    /// kernel of eight lanes decides for its eight (`mpm::fast::constitutive::strains`).
    #[inline(always)]
    pub fn by_halves(self) -> M16 {
        let half = |b: u16| if b == 0xff { 0xff } else { 0 };
        M16(half(self.0 & 0xff) | half(self.0 >> 8) << 8)
    }
    /// All sixteen lanes true.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.0 == u16::MAX
    }
}

impl Neg for F16 {
    type Output = F16;
    #[inline(always)]
    fn neg(self) -> F16 {
        F16::from_int(unsafe { _mm512_xor_si512(self.int(), _mm512_set1_epi32(i32::MIN)) })
    }
}
impl Neg for D8 {
    type Output = D8;
    #[inline(always)]
    fn neg(self) -> D8 {
        let b =
            unsafe { _mm512_xor_si512(_mm512_castpd_si512(self.0), _mm512_set1_epi64(i64::MIN)) };
        D8(unsafe { _mm512_castsi512_pd(b) })
    }
}

impl F16 {
    #[inline(always)]
    pub fn splat(x: f32) -> F16 {
        F16(unsafe { _mm512_set1_ps(x) })
    }
    #[inline(always)]
    fn int(self) -> __m512i {
        unsafe { _mm512_castps_si512(self.0) }
    }
    #[inline(always)]
    fn from_int(b: __m512i) -> F16 {
        F16(unsafe { _mm512_castsi512_ps(b) })
    }
    /// The lanes whose bits are `(b & and) | or` of this one's bits `b`.
    #[inline(always)]
    pub(in crate::mpm::fast) fn and_or_bits(self, and: u32, or: u32) -> F16 {
        unsafe {
            let b = _mm512_and_si512(self.int(), _mm512_set1_epi32(and as i32));
            F16::from_int(_mm512_or_si512(b, _mm512_set1_epi32(or as i32)))
        }
    }
    /// The lanes whose bits are `(b >> 23) | or`: the biased exponent in the mantissa of
    /// `or`.
    #[inline(always)]
    pub(in crate::mpm::fast) fn exponent_or_bits(self, or: u32) -> F16 {
        unsafe {
            let b = _mm512_srli_epi32::<23>(self.int());
            F16::from_int(_mm512_or_si512(b, _mm512_set1_epi32(or as i32)))
        }
    }
    /// `2^k` of lanes `t = k + round` (a rounding sum whose low bits are k).
    #[inline(always)]
    pub(in crate::mpm::fast) fn power_of_two_of_rounded(self, round: u32) -> F16 {
        unsafe {
            let k = _mm512_sub_epi32(
                self.int(),
                _mm512_set1_epi32(round.wrapping_sub(127) as i32),
            );
            F16::from_int(_mm512_slli_epi32::<23>(k))
        }
    }
    /// The lanes as an array.
    #[inline(always)]
    pub fn to_array(self) -> [f32; 16] {
        let mut a = [0.0; 16];
        unsafe { _mm512_storeu_ps(a.as_mut_ptr(), self.0) };
        a
    }
    /// The lanes from an array.
    #[inline(always)]
    pub fn from_array(a: [f32; 16]) -> F16 {
        F16(unsafe { _mm512_loadu_ps(a.as_ptr()) })
    }
    vector_compare!(F16, M16, _mm512_cmp_ps_mask, lt, _CMP_LT_OQ);
    vector_compare!(F16, M16, _mm512_cmp_ps_mask, le, _CMP_LE_OQ);
    vector_compare!(F16, M16, _mm512_cmp_ps_mask, gt, _CMP_GT_OQ);
    vector_compare!(F16, M16, _mm512_cmp_ps_mask, eq, _CMP_EQ_OQ);
    /// `if m { a } else { b }`, lane by lane.
    #[inline(always)]
    pub fn select(m: M16, a: F16, b: F16) -> F16 {
        F16(unsafe { _mm512_mask_blend_ps(m.0, b.0, a.0) })
    }
    #[inline(always)]
    pub fn sqrt(self) -> F16 {
        F16(unsafe { _mm512_sqrt_ps(self.0) })
    }
    /// ±1 by the sign bit (zeros included, NaN too).
    #[inline(always)]
    pub fn signum(self) -> F16 {
        self.and_or_bits(1 << 31, 1.0f32.to_bits())
    }
    #[inline(always)]
    pub fn abs(self) -> F16 {
        F16(unsafe { _mm512_abs_ps(self.0) })
    }
    #[inline(always)]
    pub fn max(self, o: F16) -> F16 {
        F16::select(self.gt(o), self, o)
    }
    #[inline(always)]
    pub fn min(self, o: F16) -> F16 {
        F16::select(self.lt(o), self, o)
    }
    /// Eight lanes from `lo` and eight from `hi`, rounded to f32.
    #[inline(always)]
    pub fn join(lo: D8, hi: D8) -> F16 {
        unsafe {
            let (lo, hi) = (_mm512_cvtpd_ps(lo.0), _mm512_cvtpd_ps(hi.0));
            let lo = _mm512_castpd256_pd512(_mm256_castps_pd(lo));
            F16(_mm512_castpd_ps(_mm512_insertf64x4::<1>(
                lo,
                _mm256_castps_pd(hi),
            )))
        }
    }
    /// The low and high eight lanes, as f64 (exact).
    #[inline(always)]
    pub fn halves(self) -> [D8; 2] {
        unsafe {
            let hi = _mm512_extractf64x4_pd::<1>(_mm512_castps_pd(self.0));
            [
                D8(_mm512_cvtps_pd(_mm512_castps512_ps256(self.0))),
                D8(_mm512_cvtps_pd(_mm256_castpd_ps(hi))),
            ]
        }
    }
    /// The two halves of eight lanes, as [`super::F8`]s.
    #[inline(always)]
    pub fn eights(self) -> [super::F8; 2] {
        unsafe {
            let hi = _mm512_extractf64x4_pd::<1>(_mm512_castps_pd(self.0));
            [
                super::F8::from_raw(_mm512_castps512_ps256(self.0)),
                super::F8::from_raw(_mm256_castpd_ps(hi)),
            ]
        }
    }
}

impl D8 {
    #[inline(always)]
    pub fn splat(x: f64) -> D8 {
        D8(unsafe { _mm512_set1_pd(x) })
    }
    #[inline(always)]
    pub fn to_array(self) -> [f64; 8] {
        let mut a = [0.0; 8];
        unsafe { _mm512_storeu_pd(a.as_mut_ptr(), self.0) };
        a
    }
    /// Lanes 0–3 from `lo`, 4–7 from `hi`.
    #[inline(always)]
    pub fn join(lo: D4, hi: D4) -> D8 {
        unsafe {
            D8(_mm512_insertf64x4::<1>(
                _mm512_castpd256_pd512(lo.raw()),
                hi.raw(),
            ))
        }
    }
    /// Lanes 0–3 and 4–7.
    #[inline(always)]
    pub fn halves(self) -> [D4; 2] {
        unsafe {
            [
                D4::from_raw(_mm512_castpd512_pd256(self.0)),
                D4::from_raw(_mm512_extractf64x4_pd::<1>(self.0)),
            ]
        }
    }
    vector_compare!(D8, MD8, _mm512_cmp_pd_mask, lt, _CMP_LT_OQ);
    vector_compare!(D8, MD8, _mm512_cmp_pd_mask, le, _CMP_LE_OQ);
    vector_compare!(D8, MD8, _mm512_cmp_pd_mask, gt, _CMP_GT_OQ);
    /// `if m { a } else { b }`, lane by lane.
    #[inline(always)]
    pub fn select(m: MD8, a: D8, b: D8) -> D8 {
        D8(unsafe { _mm512_mask_blend_pd(m.0, b.0, a.0) })
    }
    #[inline(always)]
    pub fn sqrt(self) -> D8 {
        D8(unsafe { _mm512_sqrt_pd(self.0) })
    }
    /// ±1 by the sign bit (zeros included, NaN too).
    #[inline(always)]
    pub fn signum(self) -> D8 {
        unsafe {
            let b = _mm512_and_si512(_mm512_castpd_si512(self.0), _mm512_set1_epi64(i64::MIN));
            let one = _mm512_set1_epi64(1.0f64.to_bits() as i64);
            D8(_mm512_castsi512_pd(_mm512_or_si512(b, one)))
        }
    }
    #[inline(always)]
    pub fn abs(self) -> D8 {
        D8(unsafe { _mm512_abs_pd(self.0) })
    }
    #[inline(always)]
    pub fn max(self, o: D8) -> D8 {
        D8::select(self.gt(o), self, o)
    }
}

impl MD8 {
    /// The mask of an AVX2 mask's four lanes (`lo`) and four more (`hi`).
    #[inline(always)]
    pub fn join(lo: MD4, hi: MD4) -> MD8 {
        MD8(lo.bits() | hi.bits() << 4)
    }
}

impl_lane!(F16, M16, f32, 1e-18);
impl_lane!(D8, MD8, f64, 1e-300);

/// The 8×8 transpose of f64 lanes: lane l of output e is lane e of input l (three stages of
/// two-register shuffles, 24 instructions).
#[inline(always)]
fn transpose8(r: [__m512d; 8]) -> [__m512d; 8] {
    unsafe {
        // Pairs: (r0[j], r1[j]) for even j and odd j, likewise (r2, r3), ...
        let lo = |a: __m512d, b: __m512d| _mm512_unpacklo_pd(a, b);
        let hi = |a: __m512d, b: __m512d| _mm512_unpackhi_pd(a, b);
        let t = [
            lo(r[0], r[1]),
            hi(r[0], r[1]),
            lo(r[2], r[3]),
            hi(r[2], r[3]),
            lo(r[4], r[5]),
            hi(r[4], r[5]),
            lo(r[6], r[7]),
            hi(r[6], r[7]),
        ];
        // Quads (r0..r3)[j] for j = 0, 4 | 2, 6 (from the even pairs) and 1, 5 | 3, 7.
        let (q02, q13) = (
            _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13),
            _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15),
        );
        let p = |a: __m512d, i: __m512i, b: __m512d| _mm512_permutex2var_pd(a, i, b);
        let u = [
            p(t[0], q02, t[2]), // j = 0 | 4, rows 0..3
            p(t[1], q02, t[3]), // j = 1 | 5
            p(t[0], q13, t[2]), // j = 2 | 6
            p(t[1], q13, t[3]), // j = 3 | 7
            p(t[4], q02, t[6]), // rows 4..7
            p(t[5], q02, t[7]),
            p(t[4], q13, t[6]),
            p(t[5], q13, t[7]),
        ];
        let (first, second) = (
            _mm512_setr_epi64(0, 1, 2, 3, 8, 9, 10, 11),
            _mm512_setr_epi64(4, 5, 6, 7, 12, 13, 14, 15),
        );
        [
            p(u[0], first, u[4]),
            p(u[1], first, u[5]),
            p(u[2], first, u[6]),
            p(u[3], first, u[7]),
            p(u[0], second, u[4]),
            p(u[1], second, u[5]),
            p(u[2], second, u[6]),
            p(u[3], second, u[7]),
        ]
    }
}

/// The lanes of eight matrices: lane l of entry (c, r) is `m[l]`'s. Each matrix's first
/// eight entries by one 64-byte load and an 8×8 transpose ([`transpose8`]), the ninth by a
/// masked load a lane.
#[inline(always)]
pub fn lanes_of_8(m: &[glam::DMat3; 8]) -> super::M3<D8> {
    const { assert!(size_of::<glam::DMat3>() == 9 * size_of::<f64>()) };
    let p = m.as_ptr() as *const f64;
    // SAFETY: matrix l's entry e is the f64 at 9 l + e (asserted: nine f64 by columns), so
    // the loads reach 9·7 + 8 = 71 at most, within the 72; the masked loads read only lane
    // l, at 8 l + 8 + l = 9 l + 8.
    unsafe {
        let rows: [__m512d; 8] = std::array::from_fn(|l| _mm512_loadu_pd(p.add(9 * l)));
        let mut ninth = _mm512_setzero_pd();
        for l in 0..8 {
            ninth = _mm512_mask_loadu_pd(ninth, 1 << l, p.add(8 * l + 8));
        }
        let e = transpose8(rows);
        let d = |k: usize| D8(if k == 8 { ninth } else { e[k] });
        [[d(0), d(1), d(2)], [d(3), d(4), d(5)], [d(6), d(7), d(8)]]
    }
}

/// [`lanes_of_8`] of eight f32 matrices (glam's `Mat3`), each entry taken as f64 (exactly):
/// each matrix's first eight entries by one 32-byte load and a conversion to eight f64, the
/// ninth by a scalar a lane.
#[inline(always)]
pub fn lanes_of_8_f32(m: &[glam::Mat3; 8]) -> super::M3<D8> {
    const { assert!(size_of::<glam::Mat3>() == 9 * size_of::<f32>()) };
    let p = m.as_ptr() as *const f32;
    // SAFETY: matrix l's entry e is the f32 at 9 l + e (asserted: nine f32 by columns), so
    // the 32-byte loads reach 9·7 + 7 = 70 at most and the scalars 9·7 + 8 = 71, within
    // the 72.
    unsafe {
        let rows: [__m512d; 8] =
            std::array::from_fn(|l| _mm512_cvtps_pd(_mm256_loadu_ps(p.add(9 * l))));
        let e8 = |l: usize| f64::from(*p.add(9 * l + 8));
        let ninth = _mm512_setr_pd(e8(0), e8(1), e8(2), e8(3), e8(4), e8(5), e8(6), e8(7));
        let e = transpose8(rows);
        let d = |k: usize| D8(if k == 8 { ninth } else { e[k] });
        [[d(0), d(1), d(2)], [d(3), d(4), d(5)], [d(6), d(7), d(8)]]
    }
}

/// The inverse of [`lanes_of_8`]: an 8×8 transpose and a 64-byte store a matrix, the ninth
/// entries by masked stores.
#[inline(always)]
pub fn store_lanes_8(m: &super::M3<D8>, to: &mut [glam::DMat3; 8]) {
    let p = to.as_mut_ptr() as *mut f64;
    let e = |k: usize| m[k / 3][k % 3].0;
    let rows = transpose8([e(0), e(1), e(2), e(3), e(4), e(5), e(6), e(7)]);
    // SAFETY: as in `lanes_of_8`, within the 72 f64 of the eight matrices.
    unsafe {
        for (l, row) in rows.into_iter().enumerate() {
            _mm512_storeu_pd(p.add(9 * l), row);
        }
        for l in 0..8 {
            _mm512_mask_storeu_pd(p.add(8 * l + 8), 1 << l, e(8));
        }
    }
}

/// The sixteen lanes of `m` into sixteen f32 matrices (glam's `Mat3`, nine f32 by columns):
/// the first eight entries of matrices l and l + 8 from two 8×8 transposes side by side (the
/// two 256-bit halves of each register), stored 32 bytes a matrix; the ninth by masked
/// stores.
#[inline(always)]
pub fn store_lanes_16(m: &super::M3<F16>, to: &mut [glam::Mat3; 16]) {
    const { assert!(size_of::<glam::Mat3>() == 9 * size_of::<f32>()) };
    let p = to.as_mut_ptr() as *mut f32;
    let e = |k: usize| m[k / 3][k % 3].0;
    // SAFETY: matrix l's entry k is the f32 at 9 l + k (asserted), so the 32-byte stores
    // reach 9·15 + 7 = 142 at most and the masked ones write lane l at 8 l + 8 + l = 9 l + 8,
    // within the 144.
    unsafe {
        let (lo, hi) = (_mm512_unpacklo_ps, _mm512_unpackhi_ps);
        let t = [
            lo(e(0), e(1)),
            hi(e(0), e(1)),
            lo(e(2), e(3)),
            hi(e(2), e(3)),
            lo(e(4), e(5)),
            hi(e(4), e(5)),
            lo(e(6), e(7)),
            hi(e(6), e(7)),
        ];
        let (a, b) = (_mm512_shuffle_ps::<0x44>, _mm512_shuffle_ps::<0xee>);
        let u = [
            a(t[0], t[2]),
            b(t[0], t[2]),
            a(t[1], t[3]),
            b(t[1], t[3]),
            a(t[4], t[6]),
            b(t[4], t[6]),
            a(t[5], t[7]),
            b(t[5], t[7]),
        ];
        // Within each 256-bit half: the low (high) 128 bits of the first and of the second.
        let first = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27);
        let second = _mm512_setr_epi32(4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31);
        for j in 0..4 {
            for (at, idx) in [(j, first), (j + 4, second)] {
                let z = _mm512_permutex2var_ps(u[j], idx, u[j + 4]);
                let high = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(z)));
                _mm256_storeu_ps(p.add(9 * at), _mm512_castps512_ps256(z));
                _mm256_storeu_ps(p.add(9 * (at + 8)), high);
            }
        }
        for l in 0..16 {
            _mm512_mask_storeu_ps(p.add(8 * l + 8), 1 << l, e(8));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The loads and stores put lane l of entry (c, r) at matrix l's column c, row r, and
    /// write nothing past the matrices.
    #[test]
    fn the_transposes_are_lane_by_lane() {
        if !(crate::math::has_avx2() && crate::math::has_avx512vl()) {
            return;
        }
        #[target_feature(enable = "avx2,avx512f,avx512vl")]
        fn check() {
            let value = |l: usize, k: usize| (100 * l + k) as f64 + 0.5;
            let m: [glam::DMat3; 8] = std::array::from_fn(|l| {
                glam::DMat3::from_cols_array(&std::array::from_fn(|k| value(l, k)))
            });
            let lanes = lanes_of_8(&m);
            for (k, l) in (0..9).flat_map(|k| (0..8).map(move |l| (k, l))) {
                assert_eq!(
                    lanes[k / 3][k % 3].to_array()[l],
                    value(l, k),
                    "entry {k}, lane {l}"
                );
            }
            // Into the middle of a longer run, so that a store past the eight would show.
            let mut out = [glam::DMat3::from_diagonal(glam::DVec3::splat(-1.0)); 10];
            store_lanes_8(&lanes, (&mut out[1..9]).try_into().unwrap());
            assert_eq!(&out[1..9], &m[..]);
            assert_eq!(out[0], out[9]);
            assert_eq!(out[0], glam::DMat3::from_diagonal(glam::DVec3::splat(-1.0)));

            let f = |l: usize, k: usize| (100 * l + k) as f32 + 0.25;
            let e: [F16; 9] =
                std::array::from_fn(|k| F16::from_array(std::array::from_fn(|l| f(l, k))));
            let m16 = [[e[0], e[1], e[2]], [e[3], e[4], e[5]], [e[6], e[7], e[8]]];
            let mut out = [glam::Mat3::from_diagonal(glam::Vec3::splat(-1.0)); 18];
            store_lanes_16(&m16, (&mut out[1..17]).try_into().unwrap());
            for l in 0..16 {
                assert_eq!(
                    out[l + 1].to_cols_array(),
                    std::array::from_fn(|k| f(l, k)),
                    "matrix {l}"
                );
            }
            assert_eq!(out[0], glam::Mat3::from_diagonal(glam::Vec3::splat(-1.0)));
            assert_eq!(out[17], out[0]);
        }
        // SAFETY: the processor has AVX2 and AVX-512F/VL (checked above).
        unsafe { check() }
    }
}
