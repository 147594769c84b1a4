//! Lanes for branch-free kernels that run several particles side by side: four f64 ([`F4`],
//! or [`D4`] where AVX runs) or eight f32 ([`F8`]), each one AVX2 register, all [`Lane`]s,
//! with the natural logarithm and the exponential written lane-wise ([`F4::ln`],
//! [`F4::exp`], [`F8::ln_1p`], [`F8::exp_m1`]): libm's are calls, one value at a time, which
//! no vector build can take apart. Four matrices go into lanes by 4×4 transposes
//! ([`lanes_of_avx`]) and back lane by lane ([`store_lanes_avx`], [`store_lanes_f32`]).
//! Where AVX-512 runs, sixteen f32 and eight f64 lanes too ([`F16`], [`D8`]: module `wide`).
//! 3-vectors ([`V3`]) and 3x3 matrices ([`M3`]) of lanes, with products that sum in glam's
//! order, so each f64 lane gets the bits glam gives its own matrix.
//!
//! F4's operations are spelled out lane by lane, `#[inline(always)]`, so a kernel written
//! with them and inlined into a `#[target_feature(enable = "avx2")]` function compiles to
//! one AVX2 instruction an operation (see [`crate::math::has_avx2`]), and to SSE2 pairs otherwise.
//! (Written as loops over the lanes, the operations made each closure of a kernel look
//! large enough to the inliner that it stayed a call, in SSE2.) Spelled out the same way,
//! eight f32 lanes came out of the vectorizer as 128-bit halves and scalars for about a
//! third of a kernel's arithmetic, so on x86-64 F8 is an AVX vector with an intrinsic an
//! operation, which only processors with AVX2 run (module `avx`); elsewhere it is an array.
//! The operations are IEEE adds, multiplies, divides and square roots, without fused
//! multiply-adds, so both builds give the same bits.
//!
//! `ln` and `exp` follow fdlibm's `__ieee754_log` and `__ieee754_exp` (Sun Microsystems'
//! freely distributable reductions and minimax polynomials), restricted to the arguments the
//! kernels meet: `ln` to positive normal numbers, `exp` to |x| < 700. Both are within one
//! unit in the last place of the exact value (tested against libm). F8's `ln_1p` and
//! `exp_m1` follow FreeBSD's `logf` and `expf` the same way, within 2 units of f32's last
//! place (3 for `ln_1p` where it rounds `1 + x`), with short series below 1e-4, where the
//! polynomials' powers would come out subnormal; `ln_1p_series` and `exp_m1_series`, for
//! |x| < 1/64 (the strains of sand), within one unit.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// What the kernels need of a lane type ([`F4`], [`F8`]): IEEE arithmetic lane by lane,
/// with `f64` constants (rounded to the lane's precision), compares into masks, selects.
/// The Jacobi rotations of [`super::eigen::sym_eigen_f4`] and [`super::eigen::sym_eigen_near_diagonal`]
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

/// [`Lane`] for a lane type, by its own methods (`splat` taking the f64 as `$elem`): the
/// arrays of `lane_type!` and the AVX vectors alike.
macro_rules! impl_lane {
    ($ty:ident, $mask:ident, $elem:ty, $tiny:expr) => {
        impl Lane for $ty {
            type Mask = $mask;
            const TINY: f64 = $tiny;
            #[inline(always)]
            fn splat(x: f64) -> Self {
                $ty::splat(x as $elem)
            }
            #[inline(always)]
            fn lt(self, o: Self) -> $mask {
                $ty::lt(self, o)
            }
            #[inline(always)]
            fn le(self, o: Self) -> $mask {
                $ty::le(self, o)
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                $ty::select(m, a, b)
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
                $ty::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $ty::abs(self)
            }
            #[inline(always)]
            fn signum(self) -> Self {
                $ty::signum(self)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                $ty::max(self, o)
            }
        }
    };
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

        impl_lane!($name, $mask, $t, $tiny);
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
#[cfg(not(target_arch = "x86_64"))]
lane_type!(
    F8,
    M8,
    f32,
    u32,
    8,
    [0 1 2 3 4 5 6 7],
    1e-18,
    "Eight f32 lanes: the constitutive kernel's middle, where the work is on strains \
     relative to the identity (module `mpm::fast::constitutive`)."
);

#[cfg(not(target_arch = "x86_64"))]
impl F8 {
    /// The lanes whose bits are `(b & and) | or` of this one's bits `b`.
    #[inline(always)]
    fn and_or_bits(self, and: u32, or: u32) -> F8 {
        let b = self.bits();
        F8::from_bits(std::array::from_fn(|l| (b[l] & and) | or))
    }
    /// The lanes whose bits are `(b >> 23) | or`: the biased exponent in the mantissa of `or`.
    #[inline(always)]
    fn exponent_or_bits(self, or: u32) -> F8 {
        let b = self.bits();
        F8::from_bits(std::array::from_fn(|l| (b[l] >> 23) | or))
    }
    /// `2^k` of lanes `t = k + round` (a rounding sum whose low bits are k).
    #[inline(always)]
    fn power_of_two_of_rounded(self, round: u32) -> F8 {
        let b = self.bits();
        F8::from_bits(std::array::from_fn(|l| {
            (b[l].wrapping_sub(round).wrapping_add(127)) << 23
        }))
    }
    /// The lanes from an array.
    #[inline(always)]
    pub fn from_array(a: [f32; 8]) -> F8 {
        F8(a)
    }
    /// The lanes as an array.
    #[inline(always)]
    pub fn to_array(self) -> [f32; 8] {
        self.0
    }
    /// Four lanes from `lo` and four from `hi`, rounded to f32.
    #[inline(always)]
    pub fn join(lo: F4, hi: F4) -> F8 {
        let (a, b) = (lo.0, hi.0);
        F8([
            a[0] as f32,
            a[1] as f32,
            a[2] as f32,
            a[3] as f32,
            b[0] as f32,
            b[1] as f32,
            b[2] as f32,
            b[3] as f32,
        ])
    }
    /// The low and high four lanes, as f64 (exact).
    #[inline(always)]
    pub fn halves(self) -> [F4; 2] {
        let a = self.0;
        [
            F4([a[0] as f64, a[1] as f64, a[2] as f64, a[3] as f64]),
            F4([a[4] as f64, a[5] as f64, a[6] as f64, a[7] as f64]),
        ]
    }
}

#[cfg(not(target_arch = "x86_64"))]
impl M8 {
    /// The lanes as the bits of a byte (lane l in bit l).
    #[inline(always)]
    pub fn bits(self) -> u8 {
        (0..8).fold(0, |b, l| b | (u8::from(self.0[l] != 0) << l))
    }
    /// `if m { a } else { b }`, lane by lane.
    #[inline(always)]
    pub fn select(m: M8, a: M8, b: M8) -> M8 {
        M8(std::array::from_fn(|l| {
            (a.0[l] & m.0[l]) | (b.0[l] & !m.0[l])
        }))
    }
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

/// Of either build of [`M8`], from its bits.
impl M8 {
    /// All lanes true if all are, else all false (the eight lanes are one half of a
    /// kernel's: `M16::by_halves`).
    #[inline(always)]
    pub fn by_halves(self) -> M8 {
        if self.all() { self } else { M8::default() }
    }
    /// All eight lanes true.
    #[inline(always)]
    pub fn all(self) -> bool {
        self.bits() == u8::MAX
    }
}

/// The f32 logarithm and exponential of a lane type `$F` (F8, and F16 where AVX-512 runs), on
/// the bit operations each build provides.
macro_rules! f32_math {
    ($F:ident) => {
        impl $F {
            /// `ln(1 + x)` for `x > −1` with `1 + x` normal and finite: FreeBSD's `logf` (fdlibm's
            /// reduction `1 + x = 2^k (1 + f)`, `1 + f` in [√2/2, √2), and its degree-8 polynomial in
            /// `s = f / (2 + f)`, constants by their published bits), with `f = x` itself (k = 0)
            /// where `1 + x` is in that range, so that small x are not rounded into `1 + x` first.
            /// Within 2 units of f32's last place of the exact value there, 3 elsewhere (where
            /// `1 + x` is rounded; tested against f64's).
            #[inline(always)]
            pub fn ln_1p(self) -> $F {
                const LN2_HI: f32 = f32::from_bits(0x3f31_7180);
                const LN2_LO: f32 = f32::from_bits(0x3717_f7d1);
                const LG1: f32 = f32::from_bits(0x3f2a_aaaa); // 0xaaaaaa.0p-24
                const LG2: f32 = f32::from_bits(0x3ecc_ce13); // 0xccce13.0p-25
                const LG3: f32 = f32::from_bits(0x3e91_e9ee); // 0x91e9ee.0p-25
                const LG4: f32 = f32::from_bits(0x3e78_9e26); // 0xf89e26.0p-26
                const MANTISSA: u32 = (1 << 23) - 1;
                const ONE: u32 = 0x3f80_0000;
                // 2^23 as f32: or-ing an integer below 2^23 into its mantissa and taking 2^23 away
                // converts it exactly.
                const TWO23: u32 = 0x4b00_0000;
                let u = self + 1.0;
                let m = u.and_or_bits(MANTISSA, ONE);
                let biased = u.exponent_or_bits(TWO23) - $F::splat(f32::from_bits(TWO23));
                let high = m.gt($F::splat(std::f32::consts::SQRT_2));
                let m = $F::select(high, m * 0.5, m);
                let k = biased - $F::select(high, $F::splat(126.0), $F::splat(127.0));
                let near = $F::splat(-0.29).lt(self).and(self.lt($F::splat(0.41)));
                let f = $F::select(near, self, m - 1.0);
                let k = $F::select(near, $F::splat(0.0), k);
                // ln(1 + f): for |f| < 1e-4 its series to f³ (the rest under 1e-12 of f), so that
                // the polynomial's powers of small f do not come out subnormal (each such product
                // costs the processor a microcode assist; the strains of sand at rest are that
                // small); zeros where the other branch is taken, and f itself below 1e-18.
                let small = f.abs().lt($F::splat(1e-4));
                let fp = $F::select(small, $F::splat(0.0), f);
                let s = fp / (fp + 2.0);
                let z = s * s;
                let w = z * z;
                let t1 = w * (w * $F::splat(LG4) + $F::splat(LG2));
                let t2 = z * (w * $F::splat(LG3) + $F::splat(LG1));
                let r = t2 + t1;
                let hfsq = fp * fp * 0.5;
                let tiny = f.abs().lt($F::splat(1e-18));
                let fs = $F::select(small.and(!tiny), f, $F::splat(0.0));
                let series = fs - fs * fs * ($F::splat(0.5) - fs * (1.0 / 3.0));
                let ln_f = $F::select(
                    small,
                    $F::select(tiny, f, series),
                    fp - (hfsq - s * (hfsq + r)),
                );
                k * $F::splat(LN2_HI) + (ln_f + k * $F::splat(LN2_LO))
            }

            /// Below this |x|, [`$F::ln_1p_series`] is as close as [`$F::ln_1p`].
            pub const LN_1P_SERIES_BELOW: f32 = 1.0 / 64.0;

            /// `ln(1 + x)` for |x| < [`F8::LN_1P_SERIES_BELOW`] by its series to x⁵, a fifth of
            /// [`$F::ln_1p`]'s operations and no division: the rest of the series is under
            /// x⁶/6, 2e-10 of the value, and `x + x y` with `y = x (−½ + x (⅓ + x (−¼ + x/5)))` rounds
            /// the small correction `x y` (at most x/2 of the value), not x. Below 1e-18, x itself,
            /// with the products taken of zero, so that `x y` (about x²) does not come out subnormal
            /// (a microcode assist each). Within one unit of f32's last place (tested against f64's).
            #[inline(always)]
            pub fn ln_1p_series(self) -> $F {
                let x = $F::select(self.abs().lt($F::splat(1e-18)), $F::splat(0.0), self);
                let y = x * ((x * ((x * ((x * 0.2) - 0.25)) + (1.0 / 3.0))) - 0.5);
                self + x * y
            }

            /// `e^x − 1` for |x| < [`F8::LN_1P_SERIES_BELOW`] by its series to x⁵, as
            /// [`$F::ln_1p_series`]: `x + x y` with `y = x (½ + x (⅙ + x (1/24 + x/120)))`, the rest
            /// under x⁶/720; x itself below 1e-18. Within one unit of f32's last place (tested).
            #[inline(always)]
            pub fn exp_m1_series(self) -> $F {
                let x = $F::select(self.abs().lt($F::splat(1e-18)), $F::splat(0.0), self);
                let y =
                    x * ((x * ((x * ((x * (1.0 / 120.0)) + (1.0 / 24.0))) + (1.0 / 6.0))) + 0.5);
                self + x * y
            }

            /// `e^x − 1` for |x| < 80: FreeBSD's `expf` (fdlibm's reduction `x = k ln 2 + r`,
            /// |r| ≤ ln 2 / 2, and its rational approximation of e^r, constants by their published
            /// bits) for `e^r − 1` without the 1, then `2^k (e^r − 1) + (2^k − 1)`; k = 0 where
            /// |x| ≤ 0.3456 (fdlibm's k = 0 range), so small x keep their digits. Within 2 units of
            /// f32's last place (tested against f64's).
            #[inline(always)]
            pub fn exp_m1(self) -> $F {
                const LN2_HI: f32 = f32::from_bits(0x3f31_7200);
                const LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
                const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
                const P1: f32 = f32::from_bits(0x3e2a_aaa8); // 0xaaaaa8.0p-26
                const P2: f32 = f32::from_bits(0xbb35_5215); // -0xb55215.0p-32
                // 1.5 · 2^23: adding it rounds to the nearest integer, which then sits in the low
                // bits of the sum.
                const ROUND: f32 = 12_582_912.0;
                let near = self.abs().le($F::splat(0.3456));
                // For |x| < 1e-4 the series to x³ (as in `ln_1p`, no subnormal powers), x itself
                // below 1e-18; zeros where the other branch is taken.
                let small = self.abs().lt($F::splat(1e-4));
                let tiny = self.abs().lt($F::splat(1e-18));
                let xs = $F::select(small.and(!tiny), self, $F::splat(0.0));
                let series = xs + xs * xs * ($F::splat(0.5) + xs * (1.0 / 6.0));
                let x = $F::select(small, $F::splat(0.0), self);
                let t = $F::select(near, $F::splat(ROUND), x * INV_LN2 as f64 + ROUND as f64);
                let k = t - $F::splat(ROUND);
                let hi = x - k * $F::splat(LN2_HI);
                let lo = k * $F::splat(LN2_LO);
                let r = hi - lo;
                let rr = r * r;
                let c = r - rr * (rr * $F::splat(P2) + $F::splat(P1));
                // e^r − 1 = r − r c / (c − 2), without the 1; then e^x − 1 = 2^k (e^r − 1) + 2^k − 1.
                let em1 = r - (r * c) / (c - 2.0);
                let two_k = t.power_of_two_of_rounded(ROUND.to_bits());
                let full = $F::select(near, em1, em1 * two_k + (two_k - 1.0));
                $F::select(small, $F::select(tiny, self, series), full)
            }
        }
    };
}
f32_math!(F8);
#[cfg(target_arch = "x86_64")]
f32_math!(F16);

/// The arithmetic operator `$tr` of the vector type `$ty` (one register, `.0`) by the
/// intrinsic `$intr`, with f64 constants on either side (splatted by [`Lane::splat`],
/// rounded to the lane's precision): the AVX types (module `avx`) and the AVX-512 ones
/// (module `wide`).
#[cfg(target_arch = "x86_64")]
macro_rules! vector_op {
    ($ty:ident, $tr:ident, $f:ident, $intr:ident) => {
        impl $tr for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $f(self, o: $ty) -> $ty {
                $ty(unsafe { $intr(self.0, o.0) })
            }
        }
        impl $tr<f64> for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $f(self, o: f64) -> $ty {
                self.$f(<$ty as Lane>::splat(o))
            }
        }
        impl $tr<$ty> for f64 {
            type Output = $ty;
            #[inline(always)]
            fn $f(self, o: $ty) -> $ty {
                <$ty as Lane>::splat(self).$f(o)
            }
        }
    };
}

/// The comparison `$name` of the vector type `$ty` into its mask `$mask` by the compare
/// intrinsic `$intr` with predicate `$pred`, inside the type's `impl`.
#[cfg(target_arch = "x86_64")]
macro_rules! vector_compare {
    ($ty:ident, $mask:ident, $intr:ident, $name:ident, $pred:ident) => {
        /// Lane-wise comparison (ordered: false where either is NaN).
        #[inline(always)]
        pub fn $name(self, o: $ty) -> $mask {
            $mask(unsafe { $intr::<$pred>(self.0, o.0) })
        }
    };
}

#[cfg(target_arch = "x86_64")]
pub use avx::{D4, F8, M8, MD4};
#[cfg(target_arch = "x86_64")]
mod wide;
#[cfg(target_arch = "x86_64")]
pub use wide::{D8, F16, M16, MD8, lanes_of_8, lanes_of_8_f32, store_lanes_8, store_lanes_16};

/// Four f64 lanes where AVX runs: the constitutive kernel's f64 ends (module
/// `mpm::fast::constitutive`). On x86-64 an AVX vector with an intrinsic an operation, as
/// [`F8`]; elsewhere [`F4`].
#[cfg(not(target_arch = "x86_64"))]
pub type D4 = F4;
/// A lane mask of [`D4`].
#[cfg(not(target_arch = "x86_64"))]
pub type MD4 = M4;

/// [`F8`] and [`M8`] on x86-64: AVX vectors, each operation one intrinsic, so the kernels
/// get 256-bit f32 code whatever the vectorizer makes of them (spelled as arrays of eight,
/// a third of the kernel's f32 arithmetic came out as 128-bit halves and scalars).
///
/// **Only where the processor has AVX2**: the intrinsics are inlined into the kernels'
/// `#[target_feature(enable = "avx2")]` builds, which run after [`crate::math::has_avx2`]; outside
/// them they are calls that need AVX all the same. The solver reaches an F8 only through the
/// constitutive kernel, which it calls only after that check.
#[cfg(target_arch = "x86_64")]
mod avx {
    use super::Lane;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Eight f32 lanes (one AVX register): the constitutive kernel's middle, where the work
    /// is on strains relative to the identity (module `mpm::fast::constitutive`).
    #[derive(Clone, Copy)]
    #[repr(transparent)]
    pub struct F8(__m256);

    /// A lane mask of [`F8`]: all ones or zero per lane.
    #[derive(Clone, Copy)]
    #[repr(transparent)]
    pub struct M8(__m256);

    // SAFETY (every `unsafe` block below): the intrinsics need AVX (AVX2 for the integer
    // ones), which the callers guarantee (module doc).

    impl Default for F8 {
        #[inline(always)]
        fn default() -> F8 {
            F8::splat(0.0)
        }
    }
    impl Default for M8 {
        #[inline(always)]
        fn default() -> M8 {
            M8(unsafe { _mm256_setzero_ps() })
        }
    }
    impl std::fmt::Debug for F8 {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            self.to_array().fmt(f)
        }
    }
    impl std::fmt::Debug for M8 {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            self.lanes().fmt(f)
        }
    }

    vector_op!(F8, Add, add, _mm256_add_ps);
    vector_op!(F8, Sub, sub, _mm256_sub_ps);
    vector_op!(F8, Mul, mul, _mm256_mul_ps);
    vector_op!(F8, Div, div, _mm256_div_ps);
    vector_op!(D4, Add, add, _mm256_add_pd);
    vector_op!(D4, Sub, sub, _mm256_sub_pd);
    vector_op!(D4, Mul, mul, _mm256_mul_pd);
    vector_op!(D4, Div, div, _mm256_div_pd);

    impl Neg for F8 {
        type Output = F8;
        #[inline(always)]
        fn neg(self) -> F8 {
            F8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
        }
    }

    impl std::ops::Not for M8 {
        type Output = M8;
        #[inline(always)]
        fn not(self) -> M8 {
            M8(unsafe { _mm256_xor_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(-1))) })
        }
    }

    impl M8 {
        #[inline(always)]
        pub fn and(self, o: M8) -> M8 {
            M8(unsafe { _mm256_and_ps(self.0, o.0) })
        }
        #[inline(always)]
        pub fn or(self, o: M8) -> M8 {
            M8(unsafe { _mm256_or_ps(self.0, o.0) })
        }
        /// No lane true.
        #[inline(always)]
        pub fn none(self) -> bool {
            !self.any()
        }
        #[inline(always)]
        pub fn any(self) -> bool {
            unsafe { _mm256_movemask_ps(self.0) != 0 }
        }
        /// Lane `l`'s value.
        #[inline(always)]
        pub fn lane(self, l: usize) -> bool {
            (unsafe { _mm256_movemask_ps(self.0) } >> l) & 1 != 0
        }
        pub fn lanes(self) -> [bool; 8] {
            std::array::from_fn(|l| self.lane(l))
        }
        /// The lanes as the bits of a byte (lane l in bit l).
        #[inline(always)]
        pub fn bits(self) -> u8 {
            unsafe { _mm256_movemask_ps(self.0) as u8 }
        }
        /// `if m { a } else { b }`, lane by lane.
        #[inline(always)]
        pub fn select(m: M8, a: M8, b: M8) -> M8 {
            M8(unsafe { _mm256_blendv_ps(b.0, a.0, m.0) })
        }
        /// Lanes 0–3.
        #[inline(always)]
        pub fn low(self) -> MD4 {
            // Each 32-bit mask sign-extended to 64 bits.
            let m =
                unsafe { _mm256_cvtepi32_epi64(_mm_castps_si128(_mm256_castps256_ps128(self.0))) };
            MD4(unsafe { _mm256_castsi256_pd(m) })
        }
        /// Lanes 4–7.
        #[inline(always)]
        pub fn high(self) -> MD4 {
            let m = unsafe {
                _mm256_cvtepi32_epi64(_mm_castps_si128(_mm256_extractf128_ps::<1>(self.0)))
            };
            MD4(unsafe { _mm256_castsi256_pd(m) })
        }
        /// Lanes 0–3 from `lo`, 4–7 from `hi`.
        #[inline(always)]
        pub fn join(lo: MD4, hi: MD4) -> M8 {
            // Each 64-bit mask narrowed to 32 bits: the sign-carrying halves pack in order.
            unsafe {
                // The low 32 bits of each 64-bit lane (all ones or zero alike).
                let idx = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
                let lo = _mm256_permutevar8x32_ps(_mm256_castpd_ps(lo.0), idx);
                let hi = _mm256_permutevar8x32_ps(_mm256_castpd_ps(hi.0), idx);
                M8(_mm256_permute2f128_ps::<0x20>(lo, hi))
            }
        }
    }

    impl F8 {
        #[inline(always)]
        pub fn splat(x: f32) -> F8 {
            F8(unsafe { _mm256_set1_ps(x) })
        }
        /// The lanes from an array.
        #[inline(always)]
        pub fn from_array(a: [f32; 8]) -> F8 {
            F8(unsafe { _mm256_loadu_ps(a.as_ptr()) })
        }
        /// The lanes whose bits are `(b & and) | or` of this one's bits `b`.
        #[inline(always)]
        pub(super) fn and_or_bits(self, and: u32, or: u32) -> F8 {
            unsafe {
                let b = _mm256_castps_si256(self.0);
                let b = _mm256_and_si256(b, _mm256_set1_epi32(and as i32));
                F8(_mm256_castsi256_ps(_mm256_or_si256(
                    b,
                    _mm256_set1_epi32(or as i32),
                )))
            }
        }
        /// The lanes whose bits are `(b >> 23) | or`: the biased exponent in the mantissa of
        /// `or`.
        #[inline(always)]
        pub(super) fn exponent_or_bits(self, or: u32) -> F8 {
            unsafe {
                let b = _mm256_srli_epi32::<23>(_mm256_castps_si256(self.0));
                F8(_mm256_castsi256_ps(_mm256_or_si256(
                    b,
                    _mm256_set1_epi32(or as i32),
                )))
            }
        }
        /// `2^k` of lanes `t = k + round` (a rounding sum whose low bits are k).
        #[inline(always)]
        pub(super) fn power_of_two_of_rounded(self, round: u32) -> F8 {
            unsafe {
                let b = _mm256_castps_si256(self.0);
                let k = _mm256_sub_epi32(b, _mm256_set1_epi32(round.wrapping_sub(127) as i32));
                F8(_mm256_castsi256_ps(_mm256_slli_epi32::<23>(k)))
            }
        }
        /// The lanes as an array.
        #[inline(always)]
        pub fn to_array(self) -> [f32; 8] {
            let mut a = [0.0; 8];
            unsafe { _mm256_storeu_ps(a.as_mut_ptr(), self.0) };
            a
        }
        /// The register (for the kernels' own stores).
        #[inline(always)]
        pub fn raw(self) -> __m256 {
            self.0
        }
        /// The lanes of a register.
        #[inline(always)]
        pub fn from_raw(x: __m256) -> F8 {
            F8(x)
        }
        vector_compare!(F8, M8, _mm256_cmp_ps, lt, _CMP_LT_OQ);
        vector_compare!(F8, M8, _mm256_cmp_ps, le, _CMP_LE_OQ);
        vector_compare!(F8, M8, _mm256_cmp_ps, gt, _CMP_GT_OQ);
        vector_compare!(F8, M8, _mm256_cmp_ps, eq, _CMP_EQ_OQ);
        /// `if m { a } else { b }`, lane by lane.
        #[inline(always)]
        pub fn select(m: M8, a: F8, b: F8) -> F8 {
            F8(unsafe { _mm256_blendv_ps(b.0, a.0, m.0) })
        }
        #[inline(always)]
        pub fn sqrt(self) -> F8 {
            F8(unsafe { _mm256_sqrt_ps(self.0) })
        }
        /// ±1 by the sign bit (zeros included, NaN too).
        #[inline(always)]
        pub fn signum(self) -> F8 {
            unsafe {
                let sign = _mm256_and_ps(self.0, _mm256_set1_ps(-0.0));
                F8(_mm256_or_ps(sign, _mm256_set1_ps(1.0)))
            }
        }
        #[inline(always)]
        pub fn abs(self) -> F8 {
            F8(unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0) })
        }
        #[inline(always)]
        pub fn max(self, o: F8) -> F8 {
            F8::select(self.gt(o), self, o)
        }
        #[inline(always)]
        pub fn min(self, o: F8) -> F8 {
            F8::select(self.lt(o), self, o)
        }
        /// Four lanes from `lo` and four from `hi`, rounded to f32.
        #[inline(always)]
        pub fn join(lo: D4, hi: D4) -> F8 {
            unsafe {
                F8(_mm256_set_m128(
                    _mm256_cvtpd_ps(hi.0),
                    _mm256_cvtpd_ps(lo.0),
                ))
            }
        }
        /// The low and high four lanes, as f64 (exact).
        #[inline(always)]
        pub fn halves(self) -> [D4; 2] {
            unsafe {
                [
                    D4(_mm256_cvtps_pd(_mm256_castps256_ps128(self.0))),
                    D4(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(self.0))),
                ]
            }
        }
    }

    /// Four f64 lanes (one AVX register): the constitutive kernel's f64 ends. Spelled as
    /// [`super::F4`]'s arrays, the vectorizer rebuilt the lanes of the kernel's 3×3
    /// products with shuffles: the trial F_E taken in F4 lanes came out at about twice the
    /// instructions of its arithmetic. With D4 the kernel's build went from 3765
    /// instructions to 3253, and callgrind counts 13% fewer instructions in it over the
    /// 64³ bench (the same bits).
    #[derive(Clone, Copy)]
    #[repr(transparent)]
    pub struct D4(__m256d);

    /// A lane mask of [`D4`]: all ones or zero per lane.
    #[derive(Clone, Copy)]
    #[repr(transparent)]
    pub struct MD4(__m256d);

    impl Default for D4 {
        #[inline(always)]
        fn default() -> D4 {
            D4::splat(0.0)
        }
    }
    impl Default for MD4 {
        #[inline(always)]
        fn default() -> MD4 {
            MD4(unsafe { _mm256_setzero_pd() })
        }
    }
    impl std::fmt::Debug for D4 {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            self.to_array().fmt(f)
        }
    }

    impl Neg for D4 {
        type Output = D4;
        #[inline(always)]
        fn neg(self) -> D4 {
            D4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl std::ops::Not for MD4 {
        type Output = MD4;
        #[inline(always)]
        fn not(self) -> MD4 {
            MD4(unsafe { _mm256_xor_pd(self.0, _mm256_castsi256_pd(_mm256_set1_epi64x(-1))) })
        }
    }

    impl MD4 {
        #[inline(always)]
        pub fn and(self, o: MD4) -> MD4 {
            MD4(unsafe { _mm256_and_pd(self.0, o.0) })
        }
        #[inline(always)]
        pub fn or(self, o: MD4) -> MD4 {
            MD4(unsafe { _mm256_or_pd(self.0, o.0) })
        }
        #[inline(always)]
        pub fn none(self) -> bool {
            unsafe { _mm256_movemask_pd(self.0) == 0 }
        }
        /// The lanes as bits (lane l in bit l).
        #[inline(always)]
        pub fn bits(self) -> u8 {
            unsafe { _mm256_movemask_pd(self.0) as u8 }
        }
    }

    impl D4 {
        #[inline(always)]
        pub fn splat(x: f64) -> D4 {
            D4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        pub fn to_array(self) -> [f64; 4] {
            let mut a = [0.0; 4];
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) };
            a
        }
        /// The register (for the kernels' own loads and stores).
        #[inline(always)]
        pub fn raw(self) -> __m256d {
            self.0
        }
        #[inline(always)]
        pub fn from_raw(x: __m256d) -> D4 {
            D4(x)
        }
        vector_compare!(D4, MD4, _mm256_cmp_pd, lt, _CMP_LT_OQ);
        vector_compare!(D4, MD4, _mm256_cmp_pd, le, _CMP_LE_OQ);
        vector_compare!(D4, MD4, _mm256_cmp_pd, gt, _CMP_GT_OQ);
        /// `if m { a } else { b }`, lane by lane.
        #[inline(always)]
        pub fn select(m: MD4, a: D4, b: D4) -> D4 {
            D4(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }
        #[inline(always)]
        pub fn sqrt(self) -> D4 {
            D4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        /// ±1 by the sign bit (zeros included, NaN too).
        #[inline(always)]
        pub fn signum(self) -> D4 {
            unsafe {
                let sign = _mm256_and_pd(self.0, _mm256_set1_pd(-0.0));
                D4(_mm256_or_pd(sign, _mm256_set1_pd(1.0)))
            }
        }
        #[inline(always)]
        pub fn abs(self) -> D4 {
            D4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        pub fn max(self, o: D4) -> D4 {
            D4::select(self.gt(o), self, o)
        }
    }

    impl_lane!(F8, M8, f32, 1e-18);
    impl_lane!(D4, MD4, f64, 1e-300);
}

impl F4 {
    /// The lanes as an array ([`D4`]'s name for it, which is F4 off x86-64).
    #[inline(always)]
    pub fn to_array(self) -> [f64; 4] {
        self.0
    }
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

/// Each of `m`, converted lane by lane (F8 from two halves: [`F8::join`]).
#[inline(always)]
pub fn join(lo: &M3<D4>, hi: &M3<D4>) -> M3<F8> {
    let mut o = [[F8::default(); 3]; 3];
    for c in 0..3 {
        for r in 0..3 {
            o[c][r] = F8::join(lo[c][r], hi[c][r]);
        }
    }
    o
}

/// The two halves of `m` ([`F8::halves`]).
#[inline(always)]
pub fn halves(m: &M3<F8>) -> [M3<D4>; 2] {
    let mut o = [[[D4::default(); 3]; 3]; 2];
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

/// [`lanes_of`] by 4×4 transposes in AVX registers: the four matrices' 36 entries lie in
/// memory one matrix after the other, so entries 0–3 and 4–7 of each are one 32-byte load
/// and the lanes of each entry one `unpack` and one `permute2f128` away; entry 8 is put
/// together from four scalars. Element by element (as [`lanes_of`] builds it), the
/// compiler loaded each entry alone and inserted it into its lane (the constitutive
/// kernel's two halves of its start basis took 130 instructions).
///
/// Only where AVX runs: inlined into an AVX2 build (the constitutive kernel's; on x86-64
/// that is the only build of the kernel that runs, `mpm::fast::constitutive::update`).
/// Elsewhere than on x86-64, [`lanes_of`].
#[inline(always)]
pub fn lanes_of_avx(m: &[glam::DMat3; 4]) -> M3<D4> {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        const { assert!(size_of::<glam::DMat3>() == 9 * size_of::<f64>()) };
        let p = m.as_ptr() as *const f64;
        // SAFETY: matrix l's entry e is the f64 at 9 l + e (DMat3 is nine f64, columns in
        // order: asserted above), and the loads reach entry 7 of matrix 3 at most (31 + 4 ≤
        // 36); AVX runs (the doc's condition).
        unsafe {
            transposed4(
                |l, at| _mm256_loadu_pd(p.add(9 * l + at)),
                |l| *p.add(9 * l + 8),
            )
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    lanes_of(m)
}

/// [`lanes_of_avx`] of four f32 matrices (glam's `Mat3`, nine f32 by columns), each entry
/// taken as f64 (exactly): entries 0–3 and 4–7 of each are one 16-byte load and one
/// conversion to four f64, then the same transposes.
///
/// Only where AVX runs, as [`lanes_of_avx`].
#[inline(always)]
pub fn lanes_of_avx_f32(m: &[glam::Mat3; 4]) -> M3<D4> {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        const { assert!(size_of::<glam::Mat3>() == 9 * size_of::<f32>()) };
        let p = m.as_ptr() as *const f32;
        // SAFETY: matrix l's entry e is the f32 at 9 l + e (asserted above: Mat3 is nine
        // f32, columns in order), and the loads reach entry 7 of matrix 3 at most (31 + 4
        // ≤ 36); AVX runs (the doc's condition).
        unsafe {
            transposed4(
                |l, at| _mm256_cvtps_pd(_mm_loadu_ps(p.add(9 * l + at))),
                |l| f64::from(*p.add(9 * l + 8)),
            )
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    lanes_of(&m.map(|m| m.as_dmat3()))
}

/// The lanes of four matrices whose entries `at..at + 4` of matrix l are `row(l, at)` (at 0
/// and 4) and entry 8 is `e8(l)`: two 4×4 transposes (an `unpack` and a `permute2f128` an
/// entry) and entry 8 put together from its four scalars ([`lanes_of_avx`]).
///
/// # Safety
/// AVX runs.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn transposed4(
    row: impl Fn(usize, usize) -> std::arch::x86_64::__m256d,
    e8: impl Fn(usize) -> f64,
) -> M3<D4> {
    use std::arch::x86_64::*;
    let mut o = [[D4::default(); 3]; 3];
    // SAFETY: AVX runs (the caller's).
    unsafe {
        for at in [0, 4] {
            let (r0, r1, r2, r3) = (row(0, at), row(1, at), row(2, at), row(3, at));
            let (lo01, hi01) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
            let (lo23, hi23) = (_mm256_unpacklo_pd(r2, r3), _mm256_unpackhi_pd(r2, r3));
            let e = [
                _mm256_permute2f128_pd::<0x20>(lo01, lo23),
                _mm256_permute2f128_pd::<0x20>(hi01, hi23),
                _mm256_permute2f128_pd::<0x31>(lo01, lo23),
                _mm256_permute2f128_pd::<0x31>(hi01, hi23),
            ];
            for (k, e) in e.into_iter().enumerate() {
                o[(at + k) / 3][(at + k) % 3] = D4::from_raw(e);
            }
        }
        o[2][2] = D4::from_raw(_mm256_setr_pd(e8(0), e8(1), e8(2), e8(3)));
    }
    o
}

/// The lanes of `m` into four matrices, the inverse of [`lanes_of_avx`], lane by lane: each
/// entry's two 128-bit halves, each half's two f64 stored alone (`movlpd`, `movhpd`). The
/// 4×4 transposes of [`lanes_of_avx`] with 32-byte stores take fewer instructions, but
/// three in eight of those stores cross a cache line (the matrices are 72 bytes apart), and
/// the two measured alike (docs/perf.md).
///
/// Only where AVX runs, as [`lanes_of_avx`].
#[inline(always)]
pub fn store_lanes_avx(m: &M3<D4>, to: &mut [glam::DMat3; 4]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        let p = to.as_mut_ptr() as *mut f64;
        let e = |k: usize| m[k / 3][k % 3].raw();
        // SAFETY: as in `lanes_of_avx`, entry k of matrix l is the f64 at 9 l + k, within
        // the four matrices (k < 9, l < 4); AVX runs (the doc's condition).
        unsafe {
            for k in 0..9 {
                let (lo, hi) = (
                    _mm256_castpd256_pd128(e(k)),
                    _mm256_extractf128_pd::<1>(e(k)),
                );
                _mm_storel_pd(p.add(k), lo);
                _mm_storeh_pd(p.add(9 + k), lo);
                _mm_storel_pd(p.add(18 + k), hi);
                _mm_storeh_pd(p.add(27 + k), hi);
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (l, to) in to.iter_mut().enumerate() {
        *to = lane(m, l);
    }
}

/// The eight lanes of `m` into eight f32 matrices (glam's `Mat3`, nine f32 by columns),
/// lane by lane (`extractps` to memory), as [`store_lanes_avx`]: with 4×4 transposes of
/// each half and 16-byte stores (the matrices 36 bytes apart, some stores across a cache
/// line), and the f64 stores transposed too, it measured slower (docs/perf.md).
///
/// Only where AVX runs, as [`lanes_of_avx`].
#[inline(always)]
pub fn store_lanes_f32(m: &M3<F8>, to: &mut [glam::Mat3; 8]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        const { assert!(size_of::<glam::Mat3>() == 9 * size_of::<f32>()) };
        let p = to.as_mut_ptr() as *mut f32;
        // SAFETY: matrix l's entry k is the f32 at 9 l + k (asserted above: Mat3 is nine
        // f32, columns in order), within the eight matrices (k < 9, l < 8); AVX runs (the
        // doc's condition).
        unsafe {
            let put = |at: usize, x: i32| *p.add(at) = f32::from_bits(x as u32);
            for k in 0..9 {
                let x = m[k / 3][k % 3].raw();
                let (lo, hi) = (_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
                put(k, _mm_extract_ps::<0>(lo));
                put(9 + k, _mm_extract_ps::<1>(lo));
                put(18 + k, _mm_extract_ps::<2>(lo));
                put(27 + k, _mm_extract_ps::<3>(lo));
                put(36 + k, _mm_extract_ps::<0>(hi));
                put(45 + k, _mm_extract_ps::<1>(hi));
                put(54 + k, _mm_extract_ps::<2>(hi));
                put(63 + k, _mm_extract_ps::<3>(hi));
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (l, to) in to.iter_mut().enumerate() {
        let mut a = [[0.0f32; 3]; 3];
        for c in 0..3 {
            for r in 0..3 {
                a[c][r] = m[c][r].0[l];
            }
        }
        *to = glam::Mat3::from_cols_array_2d(&a);
    }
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

    /// The f32 lanes' `ln_1p` and `exp_m1` against f64's, in units of f32's last place of
    /// the exact value: over the strains of sand (down to 1e-30) and far beyond (where
    /// `ln_1p` rounds `1 + x`: 3 units).
    #[test]
    fn f32_ln_1p_and_exp_m1_are_within_two_ulps() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let ulp = |y: f64| (y.abs() as f32).max(f32::MIN_POSITIVE);
        let worst = |xs: &[f32], f: fn(F8) -> F8, g: fn(f64) -> f64| {
            let mut worst = (0.0f64, 0.0f32);
            for c in xs.chunks(8) {
                let x = F8::from_array(std::array::from_fn(|l| c[l % c.len()]));
                let (x, y) = (x.to_array(), f(x).to_array());
                for l in 0..8 {
                    let exact = g(x[l] as f64);
                    let u = ulp(exact);
                    let err = (y[l] as f64 - exact).abs() / (u.next_up() - u) as f64;
                    if err > worst.0 {
                        worst = (err, x[l]);
                    }
                }
            }
            worst
        };
        let signed = |rng: &mut ChaCha8Rng, lo: f32, hi: f32| {
            let x = 10f32.powf(rng.random_range(lo..hi));
            if rng.random_bool(0.5) { x } else { -x }
        };
        let mut xs: Vec<f32> = (0..200_000)
            .map(|_| signed(&mut rng, -30.0, -0.5))
            .collect();
        xs.extend((0..100_000).map(|_| rng.random_range(-0.999f32..10.0)));
        xs.extend((0..20_000).map(|_| 10f32.powf(rng.random_range(1.0..30.0))));
        xs.extend([
            0.0, -0.29, 0.41, -0.2899, 0.4099, 1.0, -0.5, 1e-4, -1e-4, 1e-18, 3.0,
        ]);
        let (near, far): (Vec<f32>, Vec<f32>) = xs.iter().partition(|&&x| -0.29 < x && x < 0.41);
        let (u, at) = worst(&near, F8::ln_1p, f64::ln_1p);
        assert!(u <= 2.0, "ln_1p: {u} ulps at {at:e}");
        let (u, at) = worst(&far, F8::ln_1p, f64::ln_1p);
        assert!(u <= 3.0, "ln_1p (1 + x rounded): {u} ulps at {at:e}");
        let below = F8::LN_1P_SERIES_BELOW;
        let (series, _): (Vec<f32>, Vec<f32>) = near.iter().partition(|&&x| x.abs() < below);
        let edge = [
            below.next_down(),
            -below.next_down(),
            1e-18,
            -1e-18,
            1.1e-18,
            0.0,
        ];
        let series = [&series[..], &edge[..]].concat();
        assert!(series.len() > 100_000, "{}", series.len());
        let (u, at) = worst(&series, F8::ln_1p_series, f64::ln_1p);
        assert!(u <= 1.0, "ln_1p_series: {u} ulps at {at:e}");
        let mut xs: Vec<f32> = (0..200_000)
            .map(|_| signed(&mut rng, -30.0, -0.3))
            .collect();
        xs.extend((0..100_000).map(|_| rng.random_range(-20.0f32..20.0)));
        xs.extend([
            0.0, 0.3456, -0.3456, 0.3457, -0.3457, 1.0, -1.0, 79.0, -79.0, 1e-4, -1e-4,
        ]);
        let (u, at) = worst(&xs, F8::exp_m1, f64::exp_m1);
        assert!(u <= 2.0, "exp_m1: {u} ulps at {at:e}");
        let (series, _): (Vec<f32>, Vec<f32>) = xs.iter().partition(|&&x| x.abs() < below);
        let series = [&series[..], &edge[..]].concat();
        assert!(series.len() > 100_000, "{}", series.len());
        let (u, at) = worst(&series, F8::exp_m1_series, f64::exp_m1);
        assert!(u <= 1.0, "exp_m1_series: {u} ulps at {at:e}");
        assert_eq!(F8::splat(0.0).ln_1p().to_array(), [0.0; 8]);
        assert_eq!(F8::splat(0.0).exp_m1().to_array(), [0.0; 8]);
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

    /// The transposing load and store are [`lanes_of`] and [`lane`] bit for bit, zeros'
    /// signs and NaNs included, and the store writes each matrix's nine entries and no
    /// other memory; the D4 masks go to and from [`M8`]'s halves lane by lane.
    #[test]
    fn the_avx_lanes_of_four_matrices_are_the_plain_ones() {
        if !crate::math::has_avx2() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let bits = |m: &glam::DMat3| m.to_cols_array().map(f64::to_bits);
        for _ in 0..200 {
            let mut m: [glam::DMat3; 4] = std::array::from_fn(|_| {
                glam::DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-9.0..9.0)))
            });
            m[0].y_axis.z = -0.0;
            m[3].z_axis.z = f64::NAN;
            let (wide, plain) = (lanes_of_avx(&m), lanes_of(&m));
            for c in 0..3 {
                for r in 0..3 {
                    let w = wide[c][r].to_array().map(f64::to_bits);
                    assert_eq!(w, plain[c][r].0.map(f64::to_bits), "entry ({c}, {r})");
                }
            }
            // Stored between two guard matrices, which must stay as they were.
            let guard = glam::DMat3::from_cols_array(&[7.5; 9]);
            let mut out = [guard; 6];
            let four: &mut [glam::DMat3; 4] = (&mut out[1..5]).try_into().unwrap();
            store_lanes_avx(&wide, four);
            for l in 0..4 {
                assert_eq!(bits(&out[l + 1]), bits(&m[l]), "matrix {l}");
            }
            assert_eq!(bits(&out[0]), bits(&guard));
            assert_eq!(bits(&out[5]), bits(&guard));
        }
        let x = F8::from_array([1.0, -1.0, 2.0, -3.0, 0.0, 5.0, -5.0, f32::NAN]);
        let m = x.gt(F8::splat(0.0));
        let expect = [true, false, true, false, false, true, false, false];
        let lanes = |d: MD4| {
            let v = D4::select(d, D4::splat(1.0), D4::splat(0.0)).to_array();
            v.map(|x| x == 1.0)
        };
        assert_eq!([lanes(m.low()), lanes(m.high())].concat(), expect);
        assert_eq!(M8::join(m.low(), m.high()).lanes(), expect);
        assert_eq!(
            M8::join(!m.low(), m.high()).lanes()[..4],
            [false, true, false, true]
        );
    }
}
