//! Lanes for branch-free kernels that run several particles side by side: four f64 ([`F4`])
//! or eight f32 ([`F8`]), each one AVX2 register, both [`Lane`]s, with the natural logarithm
//! and the exponential of F4 written lane-wise ([`F4::ln`], [`F4::exp`]): libm's are calls,
//! one value at a time, which no vector build can take apart. 3-vectors ([`V3`]) and 3x3
//! matrices ([`M3`]) of lanes, with products that sum in glam's order, so each f64 lane gets
//! the bits glam gives its own matrix.
//!
//! Each operation is spelled out lane by lane, `#[inline(always)]`, so a kernel written
//! with them and inlined into a `#[target_feature(enable = "avx2")]` function compiles to
//! one AVX2 instruction an operation (see [`super::has_avx2`]), and to SSE2 pairs otherwise.
//! (Written as loops over the lanes, the operations made each closure of a kernel look
//! large enough to the inliner that it stayed a call, in SSE2.)
//! The operations are IEEE adds, multiplies, divides and square roots, without fused
//! multiply-adds, so both builds give the same bits.
//!
//! `ln` and `exp` follow fdlibm's `__ieee754_log` and `__ieee754_exp` (Sun Microsystems'
//! freely distributable reductions and minimax polynomials), restricted to the arguments the
//! kernels meet: `ln` to positive normal numbers, `exp` to |x| < 700. Both are within one
//! unit in the last place of the exact value (tested against libm).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// What the kernels need of a lane type ([`F4`], [`F8`]): IEEE arithmetic lane by lane,
/// with `f64` constants (rounded to the lane's precision), compares into masks, selects.
/// The Jacobi rotations of [`super::sym_eigen_f4`] and [`super::sym_eigen_near_diagonal`]
/// and the matrix helpers below are written once against it.
pub trait Lane:
    Copy
    + Default
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    type Mask: Copy + Default + std::ops::Not<Output = Self::Mask>;
    /// Below this magnitude an off-diagonal entry is taken as zero by the Jacobi rotations
    /// (their squares must stay normal).
    const TINY: f64;
    fn splat(x: f64) -> Self;
    fn lt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn none(m: Self::Mask) -> bool;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn signum(self) -> Self;
    fn max(self, o: Self) -> Self;
}

/// A lane type of `$n` lanes of `$t` (bits `$u`) and its mask type (all ones or zero per
/// lane, the form vector compares give and selects take: as `[bool; N]` the masks broke the
/// kernels' vectorization into scalar code).
macro_rules! lane_type {
    ($name:ident, $mask:ident, $t:ty, $u:ty, $n:literal, [$($i:literal)*], $tiny:expr, $doc:literal) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        #[repr(C, align(32))]
        pub struct $name(pub [$t; $n]);

        /// A lane mask of
        #[doc = concat!("[`", stringify!($name), "`].")]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
        pub struct $mask([$u; $n]);

        lane_type!(@op $name, $t, [$($i)*], Add, add, +);
        lane_type!(@op $name, $t, [$($i)*], Sub, sub, -);
        lane_type!(@op $name, $t, [$($i)*], Mul, mul, *);
        lane_type!(@op $name, $t, [$($i)*], Div, div, /);

        impl Neg for $name {
            type Output = $name;
            #[inline(always)]
            fn neg(self) -> $name {
                let a = self.0;
                $name([$(-a[$i]),*])
            }
        }

        impl std::ops::Not for $mask {
            type Output = $mask;
            #[inline(always)]
            fn not(self) -> $mask {
                let a = self.0;
                $mask([$(!a[$i]),*])
            }
        }

        impl $mask {
            #[inline(always)]
            pub fn and(self, o: $mask) -> $mask {
                let (a, b) = (self.0, o.0);
                $mask([$(a[$i] & b[$i]),*])
            }
            #[inline(always)]
            pub fn or(self, o: $mask) -> $mask {
                let (a, b) = (self.0, o.0);
                $mask([$(a[$i] | b[$i]),*])
            }
            /// No lane true.
            #[inline(always)]
            pub fn none(self) -> bool {
                !self.any()
            }
            #[inline(always)]
            pub fn any(self) -> bool {
                (0 $(| self.0[$i])*) != 0
            }
            /// Lane `l`'s value.
            #[inline(always)]
            pub fn lane(self, l: usize) -> bool {
                self.0[l] != 0
            }
            pub fn lanes(self) -> [bool; $n] {
                [$(self.lane($i)),*]
            }
        }

        impl $name {
            #[inline(always)]
            pub fn splat(x: $t) -> $name {
                $name([x; $n])
            }
            lane_type!(@compare $name, $mask, $u, [$($i)*], lt, <);
            lane_type!(@compare $name, $mask, $u, [$($i)*], le, <=);
            lane_type!(@compare $name, $mask, $u, [$($i)*], gt, >);
            lane_type!(@compare $name, $mask, $u, [$($i)*], eq, ==);
            /// `if m { a } else { b }`, lane by lane.
            #[inline(always)]
            pub fn select(m: $mask, a: $name, b: $name) -> $name {
                let (a, b, m) = (a.bits(), b.bits(), m.0);
                $name::from_bits([$((a[$i] & m[$i]) | (b[$i] & !m[$i])),*])
            }
            #[inline(always)]
            pub fn sqrt(self) -> $name {
                let a = self.0;
                $name([$(a[$i].sqrt()),*])
            }
            /// `signum` of each lane for non-NaN lanes (±1 by the sign bit, zeros included);
            /// NaN lanes give ±1 too.
            #[inline(always)]
            pub fn signum(self) -> $name {
                const SIGN: $u = 1 << (<$u>::BITS - 1);
                const ONE: $u = (1.0 as $t).to_bits();
                let b = self.bits();
                $name::from_bits([$((b[$i] & SIGN) | ONE),*])
            }
            #[inline(always)]
            pub fn abs(self) -> $name {
                let a = self.0;
                $name([$(a[$i].abs()),*])
            }
            #[inline(always)]
            pub fn max(self, o: $name) -> $name {
                // Spelled as a select: `max` has NaN rules that do not vectorize as one op.
                $name::select(self.gt(o), self, o)
            }
            #[inline(always)]
            pub fn min(self, o: $name) -> $name {
                $name::select(self.lt(o), self, o)
            }
            #[inline(always)]
            fn bits(self) -> [$u; $n] {
                let a = self.0;
                [$(a[$i].to_bits()),*]
            }
            #[inline(always)]
            fn from_bits(b: [$u; $n]) -> $name {
                $name([$(<$t>::from_bits(b[$i])),*])
            }
        }

        impl Lane for $name {
            type Mask = $mask;
            const TINY: f64 = $tiny;
            #[inline(always)]
            fn splat(x: f64) -> Self {
                $name::splat(x as $t)
            }
            #[inline(always)]
            fn lt(self, o: Self) -> $mask {
                $name::lt(self, o)
            }
            #[inline(always)]
            fn le(self, o: Self) -> $mask {
                $name::le(self, o)
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                $name::select(m, a, b)
            }
            #[inline(always)]
            fn and(a: $mask, b: $mask) -> $mask {
                a.and(b)
            }
            #[inline(always)]
            fn or(a: $mask, b: $mask) -> $mask {
                a.or(b)
            }
            #[inline(always)]
            fn none(m: $mask) -> bool {
                m.none()
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $name::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $name::abs(self)
            }
            #[inline(always)]
            fn signum(self) -> Self {
                $name::signum(self)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                $name::max(self, o)
            }
        }
    };
    (@op $name:ident, $t:ty, [$($i:literal)*], $tr:ident, $f:ident, $op:tt) => {
        impl $tr for $name {
            type Output = $name;
            #[inline(always)]
            fn $f(self, o: $name) -> $name {
                let (a, b) = (self.0, o.0);
                $name([$(a[$i] $op b[$i]),*])
            }
        }
        impl $tr<f64> for $name {
            type Output = $name;
            #[inline(always)]
            fn $f(self, o: f64) -> $name {
                self $op $name::splat(o as $t)
            }
        }
        impl $tr<$name> for f64 {
            type Output = $name;
            #[inline(always)]
            fn $f(self, o: $name) -> $name {
                $name::splat(self as $t) $op o
            }
        }
    };
    (@compare $name:ident, $mask:ident, $u:ty, [$($i:literal)*], $f:ident, $op:tt) => {
        /// Lane-wise comparison.
        #[inline(always)]
        pub fn $f(self, o: $name) -> $mask {
            let (a, b) = (self.0, o.0);
            $mask([$(if a[$i] $op b[$i] { <$u>::MAX } else { 0 }),*])
        }
    };
}

lane_type!(F4, M4, f64, u64, 4, [0 1 2 3], 1e-300, "Four f64 lanes.");
lane_type!(
    F8,
    M8,
    f32,
    u32,
    8,
    [0 1 2 3 4 5 6 7],
    1e-18,
    "Eight f32 lanes (one AVX2 register): the constitutive kernel's middle, where the \
     work is on strains relative to the identity (module `mpm::constitutive::lanes`)."
);

impl F8 {
    /// Four lanes from `lo` and four from `hi`, rounded to f32.
    #[inline(always)]
    pub fn join(lo: F4, hi: F4) -> F8 {
        let mut a = [0.0f32; 8];
        for l in 0..4 {
            a[l] = lo.0[l] as f32;
            a[l + 4] = hi.0[l] as f32;
        }
        F8(a)
    }
    /// The low and high four lanes, as f64 (exact).
    #[inline(always)]
    pub fn halves(self) -> [F4; 2] {
        let mut h = [F4::default(); 2];
        for l in 0..4 {
            h[0].0[l] = self.0[l] as f64;
            h[1].0[l] = self.0[l + 4] as f64;
        }
        h
    }
}

impl M8 {
    /// Lanes 0–3.
    #[inline(always)]
    pub fn low(self) -> M4 {
        M4(std::array::from_fn(|l| {
            if self.0[l] != 0 { u64::MAX } else { 0 }
        }))
    }
    /// Lanes 4–7.
    #[inline(always)]
    pub fn high(self) -> M4 {
        M4(std::array::from_fn(|l| {
            if self.0[l + 4] != 0 { u64::MAX } else { 0 }
        }))
    }
    /// Lanes 0–3 from `lo`, 4–7 from `hi`.
    #[inline(always)]
    pub fn join(lo: M4, hi: M4) -> M8 {
        let mut a = [0u32; 8];
        for l in 0..4 {
            a[l] = lo.0[l] as u32;
            a[l + 4] = hi.0[l] as u32;
        }
        M8(a)
    }
}

impl F4 {
    /// `[f(0), f(1), f(2), f(3)]`. (Kernels avoid `std::array::from_fn` and `map`: their
    /// closures are not inlined into a target-feature function, perf showed them as calls.)
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> f64) -> F4 {
        F4([f(0), f(1), f(2), f(3)])
    }
    /// `f` of each lane.
    #[inline(always)]
    pub fn each(self, mut f: impl FnMut(f64) -> f64) -> F4 {
        let a = self.0;
        F4([f(a[0]), f(a[1]), f(a[2]), f(a[3])])
    }
    /// `self < o` in `f64::total_cmp`'s order (the bits, magnitude flipped for negatives:
    /// −0 before +0, NaN at the ends), lane by lane.
    #[inline(always)]
    pub fn total_lt(self, o: F4) -> M4 {
        let key = |b: u64| {
            let b = b as i64;
            b ^ ((((b >> 63) as u64) >> 1) as i64)
        };
        let (a, b) = (self.bits(), o.bits());
        let mut m = [0u64; 4];
        for l in 0..4 {
            m[l] = if key(a[l]) < key(b[l]) { u64::MAX } else { 0 };
        }
        M4(m)
    }

    /// The natural logarithm of positive normal numbers (fdlibm's reduction
    /// `x = 2^k (1 + f)`, `1 + f` in [√2/2, √2), and its degree-14 minimax polynomial in
    /// `s = f / (2 + f)`). Other arguments give unspecified finite or non-finite values.
    #[inline(always)]
    #[allow(clippy::excessive_precision)] // fdlibm's constants, digits as published
    pub fn ln(self) -> F4 {
        const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
        const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
        const LG: [f64; 7] = [
            6.666_666_666_666_735_130e-1,
            3.999_999_999_940_941_908e-1,
            2.857_142_874_366_239_149e-1,
            2.222_219_843_214_978_396e-1,
            1.818_357_216_161_805_012e-1,
            1.531_383_769_920_937_332e-1,
            1.479_819_860_511_658_591e-1,
        ];
        const MANTISSA: u64 = (1 << 52) - 1;
        const ONE: u64 = 0x3ff0_0000_0000_0000;
        // 2^52 as a double: or-ing an integer below 2^52 into its mantissa and taking 2^52
        // away converts it exactly, without a (scalar, before AVX-512) i64 -> f64 convert.
        const TWO52: u64 = 0x4330_0000_0000_0000;
        let b = self.bits();
        let (mut m, mut biased) = ([0u64; 4], [0u64; 4]);
        for l in 0..4 {
            m[l] = (b[l] & MANTISSA) | ONE;
            biased[l] = TWO52 | (b[l] >> 52);
        }
        let m = F4::from_bits(m);
        let biased = F4::from_bits(biased) - f64::from_bits(TWO52);
        let high = m.gt(F4::splat(std::f64::consts::SQRT_2));
        let m = F4::select(high, m * 0.5, m);
        let k = biased - F4::select(high, F4::splat(1022.0), F4::splat(1023.0));
        let f = m - 1.0;
        let s = f / (f + 2.0);
        let z = s * s;
        let w = z * z;
        let t1 = w * (LG[1] + w * (LG[3] + w * LG[5]));
        let t2 = z * (LG[0] + w * (LG[2] + w * (LG[4] + w * LG[6])));
        let r = t2 + t1;
        let hfsq = 0.5 * f * f;
        k * LN2_HI - ((hfsq - (s * (hfsq + r) + k * LN2_LO)) - f)
    }

    /// e^x for |x| < 700 (fdlibm's reduction `x = k ln 2 + r`, |r| ≤ ln 2 / 2, and its
    /// degree-10 rational approximation of e^r). Other arguments give unspecified values.
    #[inline(always)]
    #[allow(clippy::excessive_precision)] // fdlibm's constants, digits as published
    pub fn exp(self) -> F4 {
        const LN2_HI: f64 = 6.931_471_803_691_238_164_90e-1;
        const LN2_LO: f64 = 1.908_214_929_270_587_700_02e-10;
        const INV_LN2: f64 = std::f64::consts::LOG2_E;
        const P: [f64; 5] = [
            1.666_666_666_666_660_190_37e-1,
            -2.777_777_777_701_559_338_42e-3,
            6.613_756_321_437_934_361_17e-5,
            -1.653_390_220_546_525_153_90e-6,
            4.138_136_797_057_238_460_39e-8,
        ];
        // 1.5 · 2^52: adding it rounds to the nearest integer, which then sits in the low
        // bits of the sum (no f64 -> i64 convert).
        const ROUND: f64 = 6_755_399_441_055_744.0;
        let t = self * INV_LN2 + ROUND;
        let k = t - ROUND;
        let hi = self - k * LN2_HI;
        let lo = k * LN2_LO;
        let r = hi - lo;
        let rr = r * r;
        let c = r - rr * (P[0] + rr * (P[1] + rr * (P[2] + rr * (P[3] + rr * P[4]))));
        let y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
        // 2^k from k's bits: k + 1023 in the exponent field.
        let mut two_k = t.bits();
        for b in &mut two_k {
            *b = (b.wrapping_sub(ROUND.to_bits()).wrapping_add(1023)) << 52;
        }
        let two_k = F4::from_bits(two_k);
        y * two_k
    }
}

/// A 3-vector of lanes.
pub type V3<T = F4> = [T; 3];
/// A 3×3 matrix of lanes, by columns: `m[c][r]` (glam's layout).
pub type M3<T = F4> = [V3<T>; 3];

// The matrix helpers are loops, not `std::array::from_fn` or `map`: their closures are not
// inlined into the target-feature builds (perf showed them as calls, in SSE2). Each sums in
// glam's order (`a·b = (a_x b_x + a_y b_y) + a_z b_z`, column c of `a b` is
// `(a_0 b_c0 + a_1 b_c1) + a_2 b_c2`), so a lane gets the bits glam gives its matrix.

#[inline(always)]
pub fn dot<T: Lane>(a: V3<T>, b: V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn scale<T: Lane>(a: V3<T>, s: T) -> V3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `a × b` (glam's `DVec3::cross`).
#[inline(always)]
pub fn cross<T: Lane>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1] * b[2] - b[1] * a[2],
        a[2] * b[0] - b[2] * a[0],
        a[0] * b[1] - b[0] * a[1],
    ]
}

/// Each of `m`, converted lane by lane (F8 from two F4 halves: [`F8::join`]).
#[inline(always)]
pub fn join(lo: &M3, hi: &M3) -> M3<F8> {
    let mut o = [[F8::default(); 3]; 3];
    for c in 0..3 {
        for r in 0..3 {
            o[c][r] = F8::join(lo[c][r], hi[c][r]);
        }
    }
    o
}

/// The two F4 halves of `m` ([`F8::halves`]).
#[inline(always)]
pub fn halves(m: &M3<F8>) -> [M3; 2] {
    let mut o = [[[F4::default(); 3]; 3]; 2];
    for c in 0..3 {
        for r in 0..3 {
            [o[0][c][r], o[1][c][r]] = m[c][r].halves();
        }
    }
    o
}

/// The lanes of four matrices.
#[inline(always)]
pub fn lanes_of(m: &[glam::DMat3; 4]) -> M3 {
    let mut o = [[F4::default(); 3]; 3];
    for (l, m) in m.iter().enumerate() {
        let a = m.to_cols_array_2d();
        for c in 0..3 {
            for r in 0..3 {
                o[c][r].0[l] = a[c][r];
            }
        }
    }
    o
}

/// Lane `l`'s matrix.
#[inline(always)]
pub fn lane(m: &M3, l: usize) -> glam::DMat3 {
    let mut a = [[0.0; 3]; 3];
    for c in 0..3 {
        for r in 0..3 {
            a[c][r] = m[c][r].0[l];
        }
    }
    glam::DMat3::from_cols_array_2d(&a)
}

/// `aᵀ`.
#[inline(always)]
pub fn transpose<T: Lane>(a: &M3<T>) -> M3<T> {
    let mut o = [[T::default(); 3]; 3];
    for c in 0..3 {
        for r in 0..3 {
            o[c][r] = a[r][c];
        }
    }
    o
}

/// `a b` (column c of the product is `a` times column c of `b`).
#[inline(always)]
pub fn mul<T: Lane>(a: &M3<T>, b: &M3<T>) -> M3<T> {
    let mut o = [[T::default(); 3]; 3];
    for c in 0..3 {
        for r in 0..3 {
            o[c][r] = a[0][r] * b[c][0] + a[1][r] * b[c][1] + a[2][r] * b[c][2];
        }
    }
    o
}

/// `a diag(d) bᵀ`.
#[inline(always)]
pub fn sandwich<T: Lane>(a: &M3<T>, d: V3<T>, b: &M3<T>) -> M3<T> {
    let ad = [scale(a[0], d[0]), scale(a[1], d[1]), scale(a[2], d[2])];
    let mut o = [[T::default(); 3]; 3];
    for c in 0..3 {
        for r in 0..3 {
            o[c][r] = ad[0][r] * b[0][c] + ad[1][r] * b[1][c] + ad[2][r] * b[2][c];
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Distance in units in the last place.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64).abs_diff(b.to_bits() as i64)
    }

    fn worst(f: impl Fn(F4) -> F4, g: impl Fn(f64) -> f64, xs: &[f64]) -> (u64, f64) {
        let mut worst = (0, 0.0);
        for c in xs.chunks(4) {
            let x = F4::from_fn(|l| c[l % c.len()]);
            let y = f(x);
            for l in 0..4 {
                let u = ulps(y.0[l], g(x.0[l]));
                if u > worst.0 {
                    worst = (u, x.0[l]);
                }
            }
        }
        worst
    }

    /// Within one ulp of libm over the stretches of the MPM (near 1) and far beyond.
    #[test]
    fn ln_is_libm_ln_to_one_ulp() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut xs: Vec<f64> = (0..200_000)
            .map(|_| 10f64.powf(rng.random_range(-300.0..300.0)))
            .collect();
        xs.extend((0..200_000).map(|_| 1.0 + rng.random_range(-1e-2..1e-2)));
        xs.extend((0..20_000).map(|_| 1.0 + rng.random_range(-1e-12..1e-12)));
        xs.extend([
            1.0,
            2.0,
            0.5,
            std::f64::consts::SQRT_2,
            f64::MIN_POSITIVE,
            f64::MAX,
        ]);
        let (u, at) = worst(F4::ln, f64::ln, &xs);
        assert!(u <= 1, "{u} ulps at {at:e}");
        assert_eq!(F4::splat(1.0).ln().0, [0.0; 4]);
    }

    #[test]
    fn exp_is_libm_exp_to_one_ulp() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut xs: Vec<f64> = (0..200_000)
            .map(|_| rng.random_range(-699.0..699.0))
            .collect();
        xs.extend((0..200_000).map(|_| rng.random_range(-1e-2..1e-2)));
        xs.extend((0..20_000).map(|_| rng.random_range(-1e-12..1e-12)));
        xs.extend([
            0.0,
            -0.0,
            1.0,
            -1.0,
            std::f64::consts::LN_2,
            0.5 * std::f64::consts::LN_2,
        ]);
        let (u, at) = worst(F4::exp, f64::exp, &xs);
        assert!(u <= 1, "{u} ulps at {at:e}");
        assert_eq!(F4::splat(0.0).exp().0, [1.0; 4]);
    }

    #[test]
    fn selects_and_compares_go_lane_by_lane() {
        let a = F4([1.0, -2.0, 3.0, f64::NAN]);
        let b = F4::splat(0.0);
        assert_eq!(a.gt(b).lanes(), [true, false, true, false]);
        assert_eq!(F4::select(a.gt(b), a, b).0[..3], [1.0, 0.0, 3.0]);
        assert_eq!(a.max(b).0[..3], [1.0, 0.0, 3.0]);
        assert_eq!(a.min(b).0[..3], [0.0, -2.0, 0.0]);
        assert!(a.gt(b).any() && !M4::default().any());
    }
}
