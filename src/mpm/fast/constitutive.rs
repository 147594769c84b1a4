//! The constitutive update of eight particles side by side, for the materials scenes use
//! and fits write: a Drucker–Prager or Mohr–Coulomb surface, or F (at b = 1, which is
//! Mohr–Coulomb: `material::surface`; at ½ < b < 1 without dilatancy, its envelope
//! tabulated, [`super::envelope`], with the returns of `Yield::Envelope`), with constant
//! moduli or a card's elasticity curves.
//!
//! The same update as [`crate::mpm::constitutive::update_given`] (the module doc of [`crate::mpm::constitutive`]: Hencky strains
//! `ε = ½ ln σ²` from the eigen-decomposition of `F_Eᵀ F_E`, trial stress, return, and τ and
//! F_E rebuilt in `A = F_E V` without forming U), written branch-free over lanes, its middle
//! in f32 ([`F8`], one AVX2 register of eight) and its ends in f64 ([`D4`] halves, one AVX2
//! register of four):
//!
//! - f64: the step's trial `F_E ← (I + Δt C) F_E` ([`Step`]; particle by particle, the
//!   products of `constitutive::trial`), then with B the particle's start basis (last step's V),
//!   `G = F_E B` and the shifted
//!   matrix `S = Gᵀ G − I = Bᵀ F_Eᵀ F_E B − I`. Near the identity, f32 would keep only the
//!   stretches' first digits of `F_Eᵀ F_E` itself (σ² = 1 + 2e-4 to 7 digits is the strain to
//!   3); S keeps seven digits of the strains themselves;
//! - f32: the Jacobi sweeps of S scaled to entries of at most 1
//!   ([`super::eigen::sym_eigen_near_diagonal`]): its eigenvalues λ (σ² = 1 + λ) and the
//!   rotation Q that turns B into V = B Q; the strains `e = −½ ln(1 + λ)` ([`F8::ln_1p`],
//!   which does not round 1 + λ for sand's strains, or its series where all eight are
//!   under 0.8%, [`strains`]), the trial stress `s = B e_v 1 + 2μ d`
//!   (compression positive; with curves `s = P(e_v) 1 + S(‖d‖) d/‖d‖` and the returns'
//!   constants at each lane's tangent moduli, [`super::curves`], as the scalar return takes
//!   them), the yield test and the return: Drucker–Prager's radial return
//!   and its apex;
//!   Mohr–Coulomb's with the major, middle and minor stress picked by masks (the scalar
//!   return's order, ties included), the main plane, then the edge it crossed, whose two
//!   active planes are one 2×2 linear solve for linear Mohr–Coulomb (constant Jacobian,
//!   [`LinearMc`]), then the apex; the plastic increment `Δe = e − C⁻¹(s_new)` (with
//!   curves by their inverses); τ = `A diag(τ_i / σ_i²) Aᵀ` with `A = F_E V = G Q`;
//! - f64 again for what is written to the particle's state: τ converted; the renewed basis
//!   V = B Q orthonormalised; a returned F_E as `F_E + A diag(e^{Δe_i} − 1) Vᵀ`
//!   ([`F8::exp_m1`]; it is `A diag(e^{Δe_i}) Vᵀ`, with `Δe = e_tr − e_new` the plastic
//!   strain increment and `A Vᵀ = F_E`), so the f32 correction carries the digits of Δe,
//!   not of F_E. An elastic lane keeps its trial F_E as it is.
//!
//! **Drucker–Prager without the eigen-solve.** For Drucker–Prager at constant moduli, each
//! eight lanes whose trial `F_E F_Eᵀ − I` and plastic increment are small (Frobenius norm under
//! [`SERIES_BELOW`], 1/16: sand's elastic strains, 1e-4 to a few 1e-2, are) take the same
//! update in world axes instead (`dp_series` in the kernel): an isotropic law keeps
//! everything coaxial with the left stretch `b = F_E F_Eᵀ = U Σ² Uᵀ`, so the left Hencky
//! strain `E = ½ ln b` comes from the logarithm's series in the matrix `b − I`
//! ([`ln_1p_sym`]), the stress and the return from E's trace and deviator, `τ` directly,
//! and the returned `F_E = exp(ΔE) F_E` from the exponential's series in the plastic
//! increment ([`exp_m1_sym`]), f64 as above. The series' rest is under 1e-8 of the value,
//! below f32's round-off (test). The basis is neither read nor renewed there (the next
//! eigen-solve of the particle starts from an older one and takes more sweeps). It halves
//! the constitutive pass against the eigen-solve (docs/perf.md); the DP column collapse
//! (`scenes/column_collapse.toml` with a Drucker–Prager card) moved by 3e-9 of its runout.
//! Mohr–Coulomb needs the principal stresses' order and keeps the eigen-solve.
//!
//! So the particle state stays f64 and nothing of f32 accumulates in it: an elastic step
//! leaves F_E exact, a plastic step adds its correction to about 1e-7 of the trial strain.
//! τ is recomputed every step to about 1e-6 of the trial stress (the test bounds; the
//! Jacobi sweeps stop at off-diagonals of 1e-6, [`JACOBI_TOLERANCE`]). The return's
//! acceptance tests use f32 tolerances (`ON_PLANE`, `PAST_APEX`, `EDGE_SLACK`).
//!
//! The source is written once (`kernel!`) for two widths: eight lanes (F8, AVX2 registers,
//! [`update`]) and, where the processor has AVX-512, sixteen (`F16` and `D8`, one 512-bit
//! register each, [`update16`]), which gives each lane the same bits as the eight-lane build
//! on its half (test) in about two thirds of the instructions a particle (3681 for sixteen
//! against 2815 for eight).
//!
//! A lane the kernel does not finish goes back to the caller (`None`), which runs the scalar
//! update on it: degenerate stretches (σ² ≤ 1e-4 here, where 1 + λ keeps too few digits in
//! f32, or det F_E ≤ 0). The results agree with the scalar update to the kernel's f32
//! digits (test). The f32 middle in AVX registers is what makes the kernel fast: it runs the
//! constitutive pass about twice as fast as the f64 four-lane kernel it replaced
//! (docs/perf.md).

use glam::{DMat3, Mat3};

use super::curves::Pieces;
use super::eigen::sym_eigen_near_diagonal;
use super::envelope::{EnvelopeTable, HIGHEST_PA, INTERVALS, LOWEST_PA};
use super::lanes::{
    D4, F8, Lane, M3, M8, V3, cross, dot, halves, join, lanes_of_avx, lanes_of_avx_f32, mul,
    sandwich, scale, store_lanes_avx, store_lanes_f32, transpose,
};
use crate::material::Surface;
use crate::mpm::constitutive::hencky::Elastic;
use crate::mpm::constitutive::mohr_coulomb::LinearMc;
use crate::mpm::constitutive::principal::{Angles, Booked, Case};

/// Drucker–Prager's surface `q − slope p − cohesion`; `m_psi` the potential's slope
/// 6 sin ψ / (3 − sin ψ); `apex` the apex's mean stress (compression positive) if there is
/// one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct DruckerPrager {
    slope: f64,
    cohesion_pa: f64,
    m_psi: f64,
    apex: Option<f64>,
}

/// What the kernel needs of a material it applies to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Kernel {
    elastic: Moduli,
    surface: Yield,
}

/// The elastic law in the kernel's terms.
#[derive(Debug, Clone, Copy, PartialEq)]
// Read in place through the material's kernel; boxed, the curves were a pointer away.
#[allow(clippy::large_enum_variant)]
enum Moduli {
    /// `s = B e_v + 2μ d`.
    Constant { bulk: f64, shear: f64 },
    /// The card's curves B(e_v) and μ(‖d‖) laid out for the lanes ([`Pieces`]):
    /// `s = P(e_v) + S(‖d‖) d/‖d‖`, the return through the tangent moduli at the trial
    /// strain, the returned strain by the curves' inverses (`hencky::Elastic`'s law).
    Curves { bulk: Pieces, shear: Pieces },
}

#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // as `Moduli`
enum Yield {
    DruckerPrager(DruckerPrager),
    /// `(s1 − s3) − 2 c cos φ − (s1 + s3) sin φ`, and the constants of its returns
    /// (linear: each is one linear solve).
    MohrCoulomb {
        two_c_cos: f64,
        sin: f64,
        /// At constant moduli.
        returns: LinearMc,
        /// At unit bulk modulus and zero shear modulus, and the other way round: every
        /// constant of the returns is linear in the two moduli, so at each lane's tangent
        /// moduli (curves) they are these two combined.
        unit: [LinearMc; 2],
        apex: Option<f64>,
    },
    /// F at ½ < b < 1 without dilatancy: `f = r − R_env(m)`, the envelope tabulated
    /// ([`EnvelopeTable`]). The flow `(1, 0, −1)` keeps the circle's centre and takes `2μΔγ`
    /// off its radius, so the main plane's return is `r_new = R_env(m)`; every flow keeps
    /// p, so an edge is a root in one unknown and a trial past the apex goes there. The
    /// lanes take all of these, and hand the lanes whose centre is outside the table (or an
    /// edge that does not converge) to the scalar update.
    Envelope {
        table: EnvelopeTable,
        tension_pa: f64,
    },
}

impl Kernel {
    /// The kernel of `m`, if it applies.
    pub(crate) fn of(elastic: &Elastic, surface: &Surface, angles: &Angles) -> Option<Self> {
        let (elastic, (bulk_pa, shear_pa)) = match elastic {
            Elastic::Constant { bulk_pa, shear_pa } => (
                Moduli::Constant {
                    bulk: *bulk_pa,
                    shear: *shear_pa,
                },
                (*bulk_pa, *shear_pa),
            ),
            Elastic::Curves { bulk, shear } => (
                Moduli::Curves {
                    bulk: Pieces::of(bulk)?,
                    shear: Pieces::of(shear)?,
                },
                // The returns' constants at constant moduli are not used with curves.
                (1.0, 1.0),
            ),
        };
        let mohr_coulomb = |cohesion_pa: f64, angles: &Angles| {
            let (sin, cos) = angles.mohr_coulomb;
            Yield::MohrCoulomb {
                two_c_cos: 2.0 * cohesion_pa * cos,
                sin,
                returns: LinearMc::of(bulk_pa, shear_pa, angles),
                unit: [
                    LinearMc::of(1.0, 0.0, angles),
                    LinearMc::of(0.0, 1.0, angles),
                ],
                apex: angles.apex_pa,
            }
        };
        let surface = match *surface {
            Surface::DruckerPrager { slope, cohesion_pa } => {
                let sp = angles.sin_psi;
                Yield::DruckerPrager(DruckerPrager {
                    slope,
                    cohesion_pa,
                    m_psi: 6.0 * sp / (3.0 - sp),
                    apex: angles.apex_pa,
                })
            }
            Surface::MohrCoulomb { cohesion_pa, .. } => mohr_coulomb(cohesion_pa, angles),
            // F with b = 1 is Mohr–Coulomb: the circle touching τ = A (σ_n + T), sin φ =
            // A / √(1 + A²), c = A T, its apex at the tension T (`material::surface`).
            Surface::NonlinearMc {
                a,
                tension_pa,
                exponent: 1.0,
            } => {
                let h = (1.0 + a * a).sqrt();
                let angles = Angles {
                    mohr_coulomb: (a / h, 1.0 / h),
                    ..*angles
                };
                mohr_coulomb(a * tension_pa, &angles)
            }
            Surface::NonlinearMc { tension_pa, .. } if angles.sin_psi == 0.0 => Yield::Envelope {
                table: EnvelopeTable::of(surface)?,
                tension_pa,
            },
            Surface::NonlinearMc { .. } => return None,
        };
        Some(Self { elastic, surface })
    }
}

/// Particles a call of [`update`] takes: eight f32 lanes, one AVX2 register.
pub(crate) const KERNEL_LANES: usize = 8;
const L: usize = KERNEL_LANES;

/// The step the particles' F_E take before the update: `F_E ← (I + Δt C) F_E`, with C the
/// particles' affine velocity field from G2P.
#[derive(Clone, Copy)]
pub struct Step<'a, const N: usize = L> {
    pub c: &'a [Mat3; N],
    pub dt: f64,
}

impl Step<'_> {
    /// No step: the trial F_E is the F_E given (tests).
    #[cfg(test)]
    pub(crate) const NONE: Step<'static> = Step {
        c: &[Mat3::ZERO; L],
        dt: 0.0,
    };
}

/// The kernel's Jacobi sweeps stop at off-diagonals of this size relative to the largest
/// entry of the shifted matrix `S = Vᵀ F_Eᵀ F_E V − I` (f32: a few units of its round-off).
/// Dropping off-diagonals of relative size δ moves the principal strains by about δ² |S| and
/// the principal axes by about δ where the strains are apart, which changes τ by about
/// δ |τ|: 1e-6 of the stress.
const JACOBI_TOLERANCE: f64 = 1e-6;
/// And at off-diagonals of S under this, whatever its size, as the f64 eigen-solves stop at
/// 1e-12 of `F_Eᵀ F_E` ([`super::EIGEN_TOLERANCE_MPM`]): it moves the strains by about
/// 1e-11 and τ by about 2μ 1e-11 (2e-4 Pa for μ = 1e7 Pa). Without it, the stress-free
/// particles of a flow, whose S is round-off, were diagonalised to 1e-6 of their own size:
/// a fifth of the groups of eight took four or five sweeps (64³ bench).
const JACOBI_FLOOR: f64 = 1e-11;
/// Below this σ² (or with det F_E ≤ 0) the lane goes back to the caller's scalar update: in
/// f32, 1 + λ near 0 keeps too few digits.
const TINY_STRETCH2_F32: f32 = 1e-4;
/// The f32 tolerances of the return's acceptance tests (the scalar return's, in f64, are
/// 1e-8, 1e-9 and 1e-12): the main plane's yield value after the return, relative to the
/// pressure (at least 1 kPa); the apex's mean stress, relative; a negative Δγ of an edge
/// return, relative to the main plane's.
const ON_PLANE: f64 = 1e-5;
const PAST_APEX: f64 = 1e-6;
const EDGE_SLACK: f64 = 1e-5;
/// Newton steps of F's edge return in the lanes, after its linearised start (f32's digits
/// from there: the test's).
const EDGE_NEWTON: usize = 3;

/// What [`update`] books of eight particles besides their state, which it writes itself:
/// which lanes it finished and which return each took, as bits (lane l in bit l), and the
/// dissipation and plastic strain of each.
#[derive(Default, Clone, Copy)]
pub(crate) struct Solved {
    /// Each lane's, as f64 written inside the kernel's build (as `[D4; 2]` read by the
    /// caller, outside it, each of the four reads was a call to `_mm256_storeu_pd`).
    dissipation: [f64; L],
    plastic_strain: [f64; L],
    /// Lanes the kernel finished (not degenerate).
    regular: u8,
    plastic: u8,
    apex: u8,
    compression: u8,
    extension: u8,
}

impl Solved {
    /// The kernel finished all eight lanes (handed none back).
    #[inline(always)]
    pub fn all_regular(&self) -> bool {
        self.regular == u8::MAX
    }

    /// Each lane's dissipation (J/m3) and plastic strain (meaningful on the lanes finished).
    #[inline(always)]
    pub fn sums(&self) -> ([f64; L], [f64; L]) {
        (self.dissipation, self.plastic_strain)
    }

    /// Lane `l`'s booking, or `None` where the kernel handed the lane back (its F_E and
    /// basis left as they were) and the caller must run the scalar update.
    #[inline(always)]
    pub fn booked(&self, l: usize) -> Option<Booked> {
        let lane = |m: u8| (m >> l) & 1 != 0;
        if !lane(self.regular) {
            return None;
        }
        let case = if !lane(self.plastic) {
            Case::Elastic
        } else if lane(self.apex) {
            Case::Apex
        } else if lane(self.compression) {
            Case::EdgeCompression
        } else if lane(self.extension) {
            Case::EdgeExtension
        } else {
            Case::Plane
        };
        Some(Booked {
            dissipation_jm3: self.dissipation[l],
            plastic_strain: self.plastic_strain[l],
            case,
        })
    }
}

/// The updates of eight particles from their trial F_E, their eigen-solves started from
/// `basis` (module doc), in a target-feature build ([`solve_avx2`], or [`solve_avx512`]
/// where the processor has AVX-512VL), in place: `fe` gets the returned F_E,
/// `tau` the stress, `basis` the renewed basis (the normalised V, as the scalar update
/// renews it), except on the lanes handed back ([`Solved::booked`]), whose F_E and basis
/// stay as they were, and where Drucker–Prager's series ran (module doc), which leaves
/// the basis as it was. Written from the lanes inside the build: through a struct of lanes
/// read back by the caller, the eight lanes' 216 entries were a scalar load and store each
/// outside it.
/// The bookings go to `out`, written inside the build too (returned by value, through an
/// `Option`, they were a 160-byte `memcpy` call a group: 2.7% of a step in perf).
/// False on an x86-64 processor without AVX2, where [`F8`] does not run (the caller takes
/// the scalar update; nothing written); elsewhere [`F8`] is plain arrays of eight.
pub(crate) fn update(
    kernel: &Kernel,
    step: Step<'_>,
    fe: &mut [DMat3; L],
    tau: &mut [Mat3; L],
    basis: &mut [DMat3; L],
    out: &mut Solved,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if !crate::math::has_avx2() {
            return false;
        }
        if crate::math::has_avx512vl() {
            // SAFETY: the processor has AVX2 and AVX-512F/VL.
            unsafe { solve_avx512(kernel, step, fe, tau, basis, out) };
            return true;
        }
        // SAFETY: the processor has AVX2.
        unsafe { solve_avx2(kernel, step, fe, tau, basis, out) };
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        *out = solve(kernel, step, fe, tau, basis);
        true
    }
}

/// The updates of sixteen particles as [`update`]'s of two groups of eight, in one AVX-512
/// build of the same kernel (`sixteen_lanes`), where the processor has AVX-512F/VL: each
/// lane's result and booking is the bit-for-bit same as [`update`]'s (test), in fewer
/// instructions (one 512-bit operation for two 256-bit ones). False, nothing written, on
/// other processors (the caller takes [`update`] by halves).
pub(crate) fn update16(
    kernel: &Kernel,
    step: Step<'_, 16>,
    fe: &mut [DMat3; 16],
    tau: &mut [Mat3; 16],
    basis: &mut [DMat3; 16],
    out: &mut [Solved; 2],
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if crate::math::has_avx2() && crate::math::has_avx512vl() {
        // SAFETY: the processor has AVX2 and AVX-512F/VL.
        unsafe { solve16_avx512(kernel, step, fe, tau, basis, out) };
        return true;
    }
    let _ = (kernel, step, fe, tau, basis, out);
    false
}

/// The sixteen-lane kernel in its AVX-512 build, writing the bookings to `out`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl")]
fn solve16_avx512(
    kernel: &Kernel,
    step: Step<'_, 16>,
    fe: &mut [DMat3; 16],
    tau: &mut [Mat3; 16],
    basis: &mut [DMat3; 16],
    out: &mut [Solved; 2],
) {
    *out = sixteen_lanes::solve(kernel, step, fe, tau, basis);
}

/// [`solve`] in a target-feature build, writing the bookings to `out`.
macro_rules! solve_in {
    ($(#[$doc:meta])* $name:ident, $features:literal) => {
        $(#[$doc])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        fn $name(
            kernel: &Kernel,
            step: Step<'_>,
            fe: &mut [DMat3; L],
            tau: &mut [Mat3; L],
            basis: &mut [DMat3; L],
            out: &mut Solved,
        ) {
            *out = solve(kernel, step, fe, tau, basis);
        }
    };
}
solve_in!(
    /// [`solve`] in AVX2.
    solve_avx2,
    "avx2"
);
solve_in!(
    /// [`solve`] in AVX2 with AVX-512VL's 32 registers (`crate::math::has_avx512vl`): the
    /// same instructions and bits, fewer spills (docs/perf.md).
    solve_avx512,
    "avx2,avx512f,avx512vl"
);

/// The returned stresses of the lanes and which return each took.
struct Kinds<F: Lane> {
    s_new: V3<F>,
    /// Lanes the kernel leaves to the scalar update (F's edges).
    handed: F::Mask,
    plastic: F::Mask,
    apex: F::Mask,
    compression: F::Mask,
    extension: F::Mask,
}

/// The kernel ([`solve`]) and its f32 helpers for one lane width: `$F` (f32 lanes, masks
/// `$M`, `$L` of them) from and to two halves of f64 lanes `$D` (`$H` lanes,
/// whose matrices `$load` reads and `$store` writes, `$join` and `$halves` convert), τ
/// stored by `$store32`; `$eight` gives a lane vector's values as f64 and `$out` the
/// bookings. The source is the same for every width, so each lane gets the same operations
/// and bits at either.
macro_rules! kernel {
    (
        $F:ident, $M:ident, $D:ident, $L:expr, $H:expr,
        $load:ident, $load32:ident, $store:ident, $store32:ident, $join:ident, $halves:ident,
        $eight:ident, $out:ident -> $Out:ty, $split:ident
    ) => {
        /// The kernel proper (module doc), on `$L` lanes.
        #[inline(always)]
        #[allow(clippy::needless_range_loop)] // index loops over the 3x3 entries read best here
        pub(super) fn solve(
            k: &Kernel,
            step: Step<'_, $L>,
            fe: &mut [DMat3; $L],
            tau: &mut [Mat3; $L],
            basis: &mut [DMat3; $L],
        ) -> $Out {
            // f64, in halves: the trial F_E = (I + Δt C) F_E (super::trial's products), G = F_E B
            // (B the start basis) and S = Gᵀ G − I, the start frame's F_Eᵀ F_E relative to the
            // identity, where f32 keeps the strains' digits.
            let (fe4, c4) = (fe.as_chunks::<$H>().0, step.c.as_chunks::<$H>().0);
            // Written out: as `[0, 1].map(..)`, the closure was a call.
            let f = [
                trial_lanes(&$load32(&c4[0]), step.dt, &$load(&fe4[0])),
                trial_lanes(&$load32(&c4[1]), step.dt, &$load(&fe4[1])),
            ];
            let positive = $M::join(positive_det(&f[0]), positive_det(&f[1]));

            // Drucker–Prager at constant moduli by the logarithm's series where each eight
            // lanes' strains allow ([`dp_series`]); else (or Mohr–Coulomb, or curves) by the
            // eigen-solve below.
            if let (Yield::DruckerPrager(dp), Moduli::Constant { bulk, shear }) =
                (k.surface, k.elastic)
            {
                let m = sym_of(&$join(
                    &shifted(&transpose(&f[0])),
                    &shifted(&transpose(&f[1])),
                ));
                let small = series_holds(sym_norm2(&m));
                if small.by_halves().any() {
                    let r = dp_series(bulk, shear, dp, m);
                    let ok = small.and(r.small).by_halves();
                    if ok.all() {
                        let mut fe_out = f;
                        if r.plastic.any() {
                            let x = $halves(&sym_m3(&r.expm1));
                            let keep = [
                                r.plastic.low().and(positive.low()),
                                r.plastic.high().and(positive.high()),
                            ];
                            for h in 0..2 {
                                fe_out[h] = added_where(keep[h], &f[h], &mul(&x[h], &f[h]));
                            }
                        }
                        let fe4 = fe.as_chunks_mut::<$H>().0;
                        $store(&fe_out[0], &mut fe4[0]);
                        $store(&fe_out[1], &mut fe4[1]);
                        $store32(&sym_m3(&r.tau), tau);
                        let none = $M::default();
                        return $out(
                            ($eight(r.dissipation), $eight(r.plastic_strain)),
                            [
                                positive.bits(),
                                r.plastic.bits(),
                                r.apex.bits(),
                                none.bits(),
                                none.bits(),
                            ],
                        );
                    }
                    if ok.any() {
                        // Sixteen lanes whose halves decide apart: each as the eight-lane kernel.
                        return $split(k, step, fe, tau, basis);
                    }
                }
            }

            let basis4 = basis.as_chunks::<$H>().0;
            let b = [$load(&basis4[0]), $load(&basis4[1])];
            let g = [mul(&f[0], &b[0]), mul(&f[1], &b[1])];
            let s = $join(&shifted(&g[0]), &shifted(&g[1]));

            // f32: the eigen-solve of S scaled to entries of at most 1 (its squares stay normal).
            let zero = $F::splat(0.0);
            let mut size = zero;
            for i in 0..3 {
                for j in i..3 {
                    size = size.max(s[j][i].abs());
                }
            }
            let inv = $F::select(zero.lt(size), $F::splat(1.0) / size, zero);
            let mut sn = s;
            for i in 0..3 {
                for j in i..3 {
                    sn[j][i] = s[j][i] * inv;
                }
            }
            // Off-diagonals of S under JACOBI_FLOOR are small enough whatever S's size: scaled.
            let floor = $F::select(
                zero.lt(size),
                $F::splat(JACOBI_FLOOR as f32) * inv,
                $F::splat(1.0),
            );
            let (lambda, q) = sym_eigen_near_diagonal(&sn, JACOBI_TOLERANCE, floor);
            let lambda = [lambda[0] * size, lambda[1] * size, lambda[2] * size];
            let w = [lambda[0] + 1.0, lambda[1] + 1.0, lambda[2] + 1.0];
            let tiny = $F::splat(TINY_STRETCH2_F32);
            let regular = positive
                .and(tiny.lt(w[0]))
                .and(tiny.lt(w[1]))
                .and(tiny.lt(w[2]));

            // Trial state, compression positive: e = −½ ln(1 + λ) (`ln_1p`, which does not round
            // 1 + λ for the strains of sand), s = B e_v + 2μ d, or with curves
            // s = P(e_v) + S(‖d‖) d/‖d‖ and the tangent moduli there (the returns').
            let e = strains(lambda);
            let ev = e[0] + e[1] + e[2];
            let third = ev * (1.0 / 3.0);
            let mut s: V3<$F> = e;
            let tangent = match &k.elastic {
                Moduli::Constant { bulk, shear } => {
                    for x in &mut s {
                        *x = ev * *bulk + (*x - third) * (2.0 * *shear);
                    }
                    None
                }
                Moduli::Curves { bulk, shear } => {
                    let d = [e[0] - third, e[1] - third, e[2] - third];
                    let nd = dot(d, d).sqrt();
                    let (p, bulk_t) = bulk.integral_and_modulus(ev);
                    let (half_s, shear_t) = shear.integral_and_modulus(nd);
                    let ratio = $F::select(zero.lt(nd), half_s * 2.0 / nd, zero);
                    for (x, d) in s.iter_mut().zip(d) {
                        *x = p + ratio * d;
                    }
                    Some((bulk_t, shear_t))
                }
            };

            let kinds = match k.surface {
                Yield::DruckerPrager(dp) => {
                    let p = (s[0] + s[1] + s[2]) * (1.0 / 3.0);
                    let (a, b, c) = (s[0] - s[1], s[1] - s[2], s[2] - s[0]);
                    let q = (0.5 * (a * a + b * b + c * c)).sqrt();
                    let moduli = match (tangent, k.elastic) {
                        (Some((bulk, shear)), _) => DpModuli::tangent(bulk, shear, &dp),
                        (None, Moduli::Constant { bulk, shear }) => {
                            DpModuli::constant(bulk, shear, &dp)
                        }
                        (None, Moduli::Curves { .. }) => unreachable!("curves have tangents"),
                    };
                    let back = dp_return(&moduli, dp, p, q);
                    let mut s_new: V3<$F> = s;
                    for x in &mut s_new {
                        let on = back.p_new + back.ratio * (*x - p);
                        let r = $F::select(back.to_apex, back.p_apex, on);
                        *x = $F::select(back.plastic, r, *x);
                    }
                    Kinds {
                        handed: $M::default(),
                        plastic: back.plastic,
                        apex: back.plastic.and(back.to_apex),
                        compression: $M::default(),
                        extension: $M::default(),
                        s_new,
                    }
                }
                Yield::MohrCoulomb {
                    two_c_cos,
                    sin,
                    returns,
                    unit,
                    apex,
                } => {
                    let r: McLanes<$F> = match tangent {
                        None => McLanes::constant(&returns),
                        Some((bulk, shear)) => McLanes::tangent(&unit, bulk, shear),
                    };
                    // Below this mean stress (compression positive) a state is past the apex.
                    let (has_apex, apex_past) = match apex {
                        Some(x) => (
                            !$M::default(),
                            <$F as Lane>::splat(x - PAST_APEX * x.abs().max(1.0)),
                        ),
                        None => ($M::default(), $F::splat(0.0)),
                    };
                    let ([first, _, last], [t1, t2, t3]) = ordered(&s);
                    let yield_of = |a: $F, c: $F| (a - c) - two_c_cos - (a + c) * sin;
                    let fa = yield_of(t1, t3);
                    let outside = <$F as Lane>::splat(0.0).lt(fa);
                    let p_tr = (t1 + t2 + t3) * (1.0 / 3.0);
                    let past = |a: $F, b: $F, c: $F| {
                        let mean = (a + b + c) * (1.0 / 3.0);
                        $M::select(has_apex, mean.lt(apex_past), $M::default())
                    };
                    // 1. The main plane: valid if the order survives, on the surface, not past the apex.
                    let dg = fa / r.j11;
                    let dn = r.dn_a;
                    let (p1, p2, p3) = (t1 - dg * dn[0], t2 - dg * dn[1], t3 - dg * dn[2]);
                    let plane = p2
                        .le(p1)
                        .and(p3.le(p2))
                        .and(
                            // f32's round-off is of the stresses' size, not of their mean.
                            yield_of(p1, p3).abs().le(t1
                                .abs()
                                .max(t3.abs())
                                .max(<$F as Lane>::splat(1e3))
                                * ON_PLANE),
                        )
                        .and(!past(p1, p2, p3));
                    // 2. The edge it crossed (s1 = s2 in extension, s2 = s3 in compression), both planes
                    // active: J (Δγ_a, Δγ_b) = (f_a, f_b) at the trial state.
                    let extension = p1.lt(p2);
                    let [ec, ee] = r.edges;
                    let e_of = |c: $F, e: $F| $F::select(extension, e, c);
                    let (j12, j21, j22) = (
                        e_of(ec.j12, ee.j12),
                        e_of(ec.j21, ee.j21),
                        e_of(ec.j22, ee.j22),
                    );
                    let fb = $F::select(extension, yield_of(t2, t3), yield_of(t1, t2));
                    let det = r.j11 * j22 - j12 * j21;
                    let ga = (fa * j22 - fb * j12) / det;
                    let gb = (r.j11 * fb - j21 * fa) / det;
                    let dnb_of = |i: usize| e_of(ec.dn_b[i], ee.dn_b[i]);
                    let dnb = [dnb_of(0), dnb_of(1), dnb_of(2)];
                    let e1 = (t1 - ga * dn[0]) - gb * dnb[0];
                    let e2 = (t2 - ga * dn[1]) - gb * dnb[1];
                    let e3 = (t3 - ga * dn[2]) - gb * dnb[2];
                    // The two equal principal stresses exactly so.
                    let (m12e, m23e) = ((e1 + e2) * 0.5, (e2 + e3) * 0.5);
                    let e1 = $F::select(extension, m12e, e1);
                    let e2 = $F::select(extension, m12e, m23e);
                    let e3 = $F::select(extension, e3, m23e);
                    let slack = dg.abs() * -EDGE_SLACK;
                    let edge = slack.le(ga).and(slack.le(gb)).and(!past(e1, e2, e3));
                    // 3. The apex.
                    let a = apex.map_or(p_tr, <$F as Lane>::splat);
                    let sorted = |plane_v: $F, edge_v: $F| {
                        $F::select(plane, plane_v, $F::select(edge, edge_v, a))
                    };
                    let (n1, n2, n3) = (sorted(p1, e1), sorted(p2, e2), sorted(p3, e3));
                    let mut s_new: V3<$F> = s;
                    for k in 0..3 {
                        let v = $F::select(first[k], n1, $F::select(last[k], n3, n2));
                        s_new[k] = $F::select(outside, v, s[k]);
                    }
                    let corner = outside.and(!plane);
                    Kinds {
                        handed: $M::default(),
                        plastic: outside,
                        apex: corner.and(!edge),
                        compression: corner.and(edge).and(!extension),
                        extension: corner.and(edge).and(extension),
                        s_new,
                    }
                }
                Yield::Envelope { table, tension_pa } => {
                    let ([first, _, last], [t1, t2, t3]) = ordered(&s);
                    let (centre, radius) = ((t1 + t3) * 0.5, (t1 - t3) * 0.5);
                    let x = centre + tension_pa;
                    let (r_env, _, in_table) = envelope(&table, x);
                    // Beyond the tensile point (centre at or below −T) f is the distance to it.
                    let beyond = x.le(zero);
                    let distance = (x * x + radius * radius).sqrt();
                    let fa = $F::select(beyond, distance, radius - r_env);
                    let outside = zero.lt(fa);
                    let apex = -tension_pa;
                    let p_tr = (t1 + t2 + t3) * (1.0 / 3.0);
                    let past = p_tr.lt($F::splat((apex - PAST_APEX * apex.abs().max(1.0)) as f32));
                    // The main plane: the same centre, the radius R_env(m), if the order survives.
                    let (p1, p3) = (t1 - fa, t3 + fa);
                    let plane = t2.le(p1).and(p3.le(t2)).and(!past).and(!beyond);
                    // 2. The edge it crossed: s2 = s3 (compression, p3 above t2) or s1 = s2
                    // (extension, p1 below t2). Both flows keep p, so the edge state lies at a
                    // distance d from p: (p + d, p − d/2, p − d/2) or (p + d/2, p + d/2, p − d),
                    // its circle centred at p ± d/4 with radius 3d/4, and 3d/4 = R_env(p ± d/4)
                    // (slope 3/4 ∓ R′/4 > 0: one root), by Newton from its linearisation at p.
                    let extension = p1.lt(t2);
                    // Its Newton only where a lane needs it (most groups have none).
                    let corner_lanes = outside.and(!past).and(!plane).and(!beyond);
                    let (edge, high, low) = if corner_lanes.any() {
                        edge_of(&table, tension_pa, extension, [t1, t2, t3], p_tr, fa)
                    } else {
                        ($M::default(), zero, zero)
                    };
                    let edge = edge.and(!past).and(!beyond);
                    let known = beyond.or(in_table);
                    let handed = (!known).or(outside.and(!past).and(!plane).and(!edge));
                    let a = $F::splat(apex as f32);
                    let sorted = |plane_v: $F, edge_v: $F| {
                        $F::select(past, a, $F::select(plane, plane_v, edge_v))
                    };
                    let (n1, n2, n3) = (
                        sorted(p1, high),
                        sorted(t2, $F::select(extension, high, low)),
                        sorted(p3, low),
                    );
                    // Handed-back lanes keep the trial (their edge values may not have been
                    // worked out, and sixteen lanes must give the bits of two eights).
                    let returned = outside.and(!handed);
                    let mut s_new: V3<$F> = s;
                    for k in 0..3 {
                        let v = $F::select(first[k], n1, $F::select(last[k], n3, n2));
                        s_new[k] = $F::select(returned, v, s[k]);
                    }
                    let plastic = returned;
                    let corner = plastic.and(!past).and(!plane);
                    Kinds {
                        handed,
                        plastic,
                        apex: plastic.and(past),
                        compression: corner.and(!extension),
                        extension: corner.and(extension),
                        s_new,
                    }
                }
            };

            let (s_new, plastic) = (kinds.s_new, kinds.plastic);
            let regular = regular.and(!kinds.handed);
            // Plastic strain increment Δe = e_tr − C⁻¹ s_new (zero on elastic lanes).
            let pn = (s_new[0] + s_new[1] + s_new[2]) * (1.0 / 3.0);
            let mut de: V3<$F> = e;
            match &k.elastic {
                Moduli::Constant { bulk, shear } => {
                    let (inv_3b, inv_2mu) = (1.0 / (3.0 * bulk), 1.0 / (2.0 * shear));
                    for (de, s) in de.iter_mut().zip(s_new) {
                        let x = *de - (pn * inv_3b + (s - pn) * inv_2mu);
                        *de = $F::select(plastic, x, $F::splat(0.0));
                    }
                }
                // The strains of s_new by the curves' inverses: e_v = P⁻¹(p), and ‖d‖ =
                // S⁻¹(‖dev s‖) along dev s (`hencky::Elastic::strain`).
                Moduli::Curves { bulk, shear } if plastic.any() => {
                    let dn = [s_new[0] - pn, s_new[1] - pn, s_new[2] - pn];
                    let ns = dot(dn, dn).sqrt();
                    let ev_third = bulk.integral_inverse(pn) * (1.0 / 3.0);
                    let nd = shear.integral_inverse(ns * 0.5).max(zero);
                    let ratio = $F::select(zero.lt(ns), nd / ns, zero);
                    for (de, d) in de.iter_mut().zip(dn) {
                        let x = *de - (ev_third + ratio * d);
                        *de = $F::select(plastic, x, zero);
                    }
                }
                Moduli::Curves { .. } => de = [zero; 3],
            }
            let (dissipation, plastic_strain) =
                ($eight(dot(s_new, de)), $eight(dot(de, de).sqrt()));

            // τ = A diag(τ_i / σ_i²) Aᵀ (tension positive), A = F_E V = G Q, in f32 (and so
            // stored: `Particles::tau`).
            let a = mul(&$join(&g[0], &g[1]), &q);
            let tau_out = sandwich(
                &a,
                [-s_new[0] / w[0], -s_new[1] / w[1], -s_new[2] / w[2]],
                &a,
            );
            // The next step's start basis, V = B Q orthonormalised, in f64.
            let qh = $halves(&q);
            let mut basis_out = [renewed(&b[0], &qh[0]), renewed(&b[1], &qh[1])];
            // F_E = A diag(e^{Δe_i}) Vᵀ = F_E + A diag(e^{Δe_i} − 1) Vᵀ (A Vᵀ = F_E): the f32
            // correction to the f64 F_E carries the digits of Δe, not those of F_E. Elastic lanes
            // keep the trial F_E; when all eight do, the exponentials are not needed.
            let mut fe_out = f;
            // The lanes handed back keep their F_E and basis (the scalar update starts from them).
            let keep = [regular.low(), regular.high()];
            if plastic.any() {
                let v = mul(&$join(&b[0], &b[1]), &q);
                let step = $halves(&sandwich(&a, exp_m1s(de), &v));
                let plastic = [plastic.low(), plastic.high()];
                let plastic = [plastic[0].and(keep[0]), plastic[1].and(keep[1])];
                for h in 0..2 {
                    fe_out[h] = added_where(plastic[h], &f[h], &step[h]);
                }
            }
            for h in 0..2 {
                for c in 0..3 {
                    for r in 0..3 {
                        basis_out[h][c][r] = $D::select(keep[h], basis_out[h][c][r], b[h][c][r]);
                    }
                }
            }
            let (fe4, basis4) = (fe.as_chunks_mut::<$H>().0, basis.as_chunks_mut::<$H>().0);
            for h in 0..2 {
                $store(&fe_out[h], &mut fe4[h]);
                $store(&basis_out[h], &mut basis4[h]);
            }
            $store32(&tau_out, tau);
            $out(
                (dissipation, plastic_strain),
                [
                    regular.bits(),
                    plastic.bits(),
                    kinds.apex.bits(),
                    kinds.compression.bits(),
                    kinds.extension.bits(),
                ],
            )
        }

        /// F's edge return (the `Yield::Envelope` arm's step 2): the stresses of the edge
        /// state, the higher and the lower, and the lanes where it is valid (converged, on
        /// the table, both multipliers ≥ 0).
        #[inline(always)]
        fn edge_of(
            table: &EnvelopeTable,
            tension_pa: f64,
            extension: $M,
            [t1, t2, t3]: [$F; 3],
            p_tr: $F,
            fa: $F,
        ) -> ($M, $F, $F) {
            let zero = $F::splat(0.0);
            let q = $F::select(extension, $F::splat(-0.25), $F::splat(0.25));
            let at_p = p_tr + tension_pa;
            let (r0, dr0, mut reached) = envelope(table, at_p);
            let mut d = r0 / (0.75 - q * dr0);
            for _ in 0..EDGE_NEWTON {
                let (r, dr, inside) = envelope(table, at_p + q * d);
                d = d - (d * 0.75 - r) / (0.75 - q * dr);
                reached = reached.and(inside);
            }
            let (r, _, inside) = envelope(table, at_p + q * d);
            let scale = t1.abs().max(t3.abs()).max($F::splat(1e3));
            let met = (d * 0.75 - r).abs().le(scale * ON_PLANE);
            let (high, low) = (
                $F::select(extension, p_tr + d * 0.5, p_tr + d),
                $F::select(extension, p_tr - d, p_tr - d * 0.5),
            );
            // Both multipliers ≥ 0: the lowered stresses not above their trial values.
            let slack = fa.abs() * EDGE_SLACK;
            let order = $M::select(
                extension,
                high.le(t2 + slack).and(high.le(t1 + slack)),
                (t2 - slack).le(low),
            );
            let edge = reached.and(inside).and(met).and(order).and(zero.le(d));
            (edge, high, low)
        }

        /// Each lane's major, middle and minor stress as masks on the three components (the
        /// descending order with ties in index order, the scalar return's), and the three
        /// stresses in that order.
        #[inline(always)]
        fn ordered(s: &V3<$F>) -> ([[$M; 3]; 3], [$F; 3]) {
            let (m01, m02, m12) = (s[1].le(s[0]), s[2].le(s[0]), s[2].le(s[1]));
            let (f0, f1) = (m01.and(m02), (!m01).and(m12));
            let first = [f0, f1, !f0.or(f1)];
            let (l1, l2) = ((!m12).and(m01), m02.and(m12));
            let last = [!l1.or(l2), l1, l2];
            let mid_of = |k: usize| !first[k].or(last[k]);
            let mid = [mid_of(0), mid_of(1), mid_of(2)];
            let pick = |m: [$M; 3]| $F::select(m[0], s[0], $F::select(m[1], s[1], s[2]));
            ([first, mid, last], [pick(first), pick(mid), pick(last)])
        }

        /// F's envelope radius at `x = m + T` by its table ([`EnvelopeTable`]): `z = ln x`
        /// by the lanes' logarithm, each lane's interval's cubic fetched by index; its slope
        /// dR/dm; and the lanes inside the table.
        #[inline(always)]
        fn envelope(table: &EnvelopeTable, x: $F) -> ($F, $F, $M) {
            let inside = $F::splat(LOWEST_PA as f32)
                .le(x)
                .and(x.lt($F::splat(HIGHEST_PA as f32)));
            let x = $F::select(inside, x, $F::splat(1.0));
            let at = (((x - 1.0).ln_1p() - table.z0) * table.inv_h).to_array();
            let (mut t, mut c) = ([0f32; $L], [[0f32; $L]; 4]);
            for l in 0..$L {
                let k = (at[l].max(0.0) as usize).min(INTERVALS - 1);
                t[l] = at[l] - k as f32;
                for j in 0..4 {
                    c[j][l] = table.coefficients[k][j];
                }
            }
            let (t, [a0, a1, a2, a3]) = ($F::from_array(t), c.map($F::from_array));
            let slope = (a1 + t * (a2 * 2.0 + t * (a3 * 3.0))) * table.inv_h / x;
            (a0 + t * (a1 + t * (a2 + t * a3)), slope, inside)
        }

        /// Drucker–Prager's update without the eigen-solve, from `m = F_E F_Eᵀ − I` (the
        /// trial's, |m| under [`SERIES_BELOW`]). For an isotropic material everything is
        /// coaxial with the left stretch, so the principal update of the module doc is,
        /// in world axes: the left Hencky strain (compression positive) `E = −½ ln(I + m)`
        /// ([`ln_1p_sym`]), the trial stress `s = B tr(E) I + 2μ dev E`, its p and
        /// `q = √(3/2) |dev s|`, the same return as the eigen path's (the new stress
        /// `p_new I + (q_new/q) dev s`, or the apex's `p_apex I`), the plastic increment
        /// `ΔE = E − (p_new/(3B) I + dev s_new/(2μ))`, `τ = −s_new`, and the returned
        /// `F_E = exp(ΔE) F_E = F_E + (e^{ΔE} − I) F_E` ([`exp_m1_sym`]). `small`: the lanes
        /// whose ΔE is under [`SERIES_BELOW`] too, where its series holds.
        #[inline(always)]
        fn dp_series(bulk: f64, shear: f64, dp: DruckerPrager, m: Sym<$F>) -> Series<$F> {
            let l = ln_1p_sym(m);
            let e: Sym<$F> = [
                l[0] * -0.5,
                l[1] * -0.5,
                l[2] * -0.5,
                l[3] * -0.5,
                l[4] * -0.5,
                l[5] * -0.5,
            ];
            let ev = e[0] + e[1] + e[2];
            let third = ev * (1.0 / 3.0);
            let two_mu = 2.0 * shear;
            let mut s = e;
            for i in 0..3 {
                s[i] = ev * bulk + (e[i] - third) * two_mu;
            }
            for i in 3..6 {
                s[i] = e[i] * two_mu;
            }
            let p = (s[0] + s[1] + s[2]) * (1.0 / 3.0);
            let mut d = s;
            for i in 0..3 {
                d[i] = s[i] - p;
            }
            let q = (sym_norm2(&d) * 1.5).sqrt();
            let DpReturn {
                plastic,
                to_apex,
                p_new,
                p_apex,
                ratio,
            } = dp_return(&DpModuli::constant(bulk, shear, &dp), dp, p, q);
            let zero = <$F as Lane>::splat(0.0);
            let mut s_new = s;
            for i in 0..6 {
                let on = if i < 3 {
                    p_new + d[i] * ratio
                } else {
                    d[i] * ratio
                };
                let at_apex = if i < 3 { p_apex } else { zero };
                s_new[i] = $F::select(plastic, $F::select(to_apex, at_apex, on), s[i]);
            }
            let pn = (s_new[0] + s_new[1] + s_new[2]) * (1.0 / 3.0);
            let (inv_3b, inv_2mu) = (1.0 / (3.0 * bulk), 1.0 / two_mu);
            let mut de = e;
            for i in 0..6 {
                let elastic = if i < 3 {
                    pn * inv_3b + (s_new[i] - pn) * inv_2mu
                } else {
                    s_new[i] * inv_2mu
                };
                de[i] = $F::select(plastic, e[i] - elastic, zero);
            }
            let mut tau = s_new;
            for x in &mut tau {
                *x = -*x;
            }
            let de_norm2 = sym_norm2(&de);
            Series {
                tau,
                expm1: if plastic.any() { exp_m1_sym(de) } else { de },
                dissipation: sym_dot(&s_new, &de),
                plastic_strain: de_norm2.sqrt(),
                small: series_holds(de_norm2),
                plastic,
                apex: plastic.and(to_apex),
            }
        }

        /// Drucker–Prager's return of a trial state's mean stress p and `q` (compression
        /// positive): plastic where `q − slope p − cohesion > 0`, to the surface along the
        /// potential (`q_new`, `p_new`; the new stress `p_new I + (q_new / q) dev s`, `ratio`
        /// the factor) or, where that passes the tip or the apex, to the apex's `p_apex I`.
        /// The eigen path's principal stresses and the series' matrix take it alike.
        #[inline(always)]
        fn dp_return(moduli: &DpModuli<$F>, dp: DruckerPrager, p: $F, q: $F) -> DpReturn<$F> {
            let DruckerPrager {
                slope,
                cohesion_pa,
                apex,
                ..
            } = dp;
            let yield_value = q - slope * p - cohesion_pa;
            let plastic = <$F as Lane>::splat(0.0).lt(yield_value);
            let dg = yield_value / moduli.denominator;
            let q_new = q - moduli.three_mu * dg;
            let p_new = p + moduli.bulk_m_psi * dg;
            let past = match apex {
                Some(a) => p_new.lt(<$F as Lane>::splat(a)),
                None => $M::default(),
            };
            let to_apex = q_new.le(<$F as Lane>::splat(0.0)).or(past);
            DpReturn {
                plastic,
                to_apex,
                p_new,
                p_apex: apex.map_or(p_new, <$F as Lane>::splat),
                ratio: q_new / q,
            }
        }

        /// The compression-positive Hencky strains `−½ ln(1 + λ)` of the eigenvalues λ of S:
        /// by the logarithm's series in each eight lanes whose |λ| are all under
        /// [`F8::LN_1P_SERIES_BELOW`] (strains under 0.8%, as sand's elastic strains are), by
        /// [`F8::ln_1p`] in the others (the choice a kernel of eight lanes makes, so sixteen
        /// give the same bits); both within f32's round-off of the exact value, the series
        /// cheaper (docs/perf.md).
        #[inline(always)]
        fn strains(lambda: [$F; 3]) -> V3<$F> {
            let size = lambda[0].abs().max(lambda[1].abs()).max(lambda[2].abs());
            let under = size.lt($F::splat(F8::LN_1P_SERIES_BELOW)).by_halves();
            // Spelled out: through `map` closures, the logarithms were calls (0.38x).
            let [a, b, c] = lambda;
            let (s, f) = ($F::ln_1p_series, $F::ln_1p);
            if under.all() {
                [s(a) * -0.5, s(b) * -0.5, s(c) * -0.5]
            } else if under.none() {
                [f(a) * -0.5, f(b) * -0.5, f(c) * -0.5]
            } else {
                // Written out: as a closure, the logarithms were calls.
                [
                    $F::select(under, s(a), f(a)) * -0.5,
                    $F::select(under, s(b), f(b)) * -0.5,
                    $F::select(under, s(c), f(c)) * -0.5,
                ]
            }
        }

        /// `e^x − 1` of the plastic strain increments: by the series in each eight lanes
        /// whose increments are all under [`F8::LN_1P_SERIES_BELOW`] (a step's increments
        /// are), as [`strains`].
        #[inline(always)]
        fn exp_m1s(de: V3<$F>) -> V3<$F> {
            let size = de[0].abs().max(de[1].abs()).max(de[2].abs());
            let under = size.lt($F::splat(F8::LN_1P_SERIES_BELOW)).by_halves();
            let [a, b, c] = de;
            let (s, f) = ($F::exp_m1_series, $F::exp_m1);
            if under.all() {
                [s(a), s(b), s(c)]
            } else if under.none() {
                [f(a), f(b), f(c)]
            } else {
                [
                    $F::select(under, s(a), f(a)),
                    $F::select(under, s(b), f(b)),
                    $F::select(under, s(c), f(c)),
                ]
            }
        }
    };
}

/// The eight-lane kernel (AVX2 registers; plain arrays off x86-64).
mod eight_lanes {
    use super::*;
    kernel!(
        F8, M8, D4, 8, 4,
        lanes_of_avx, lanes_of_avx_f32, store_lanes_avx, store_lanes_f32, join, halves, eight,
        solved -> Solved, split
    );

    /// Never called: eight lanes decide as one half (`M8::by_halves`).
    #[inline(always)]
    fn split(
        _: &Kernel,
        _: Step<'_, 8>,
        _: &mut [DMat3; 8],
        _: &mut [Mat3; 8],
        _: &mut [DMat3; 8],
    ) -> Solved {
        unreachable!("eight lanes take the series as one")
    }

    /// The bookings of eight lanes.
    #[inline(always)]
    fn solved((dissipation, plastic_strain): ([f64; 8], [f64; 8]), bits: [u8; 5]) -> Solved {
        let [regular, plastic, apex, compression, extension] = bits;
        Solved {
            dissipation,
            plastic_strain,
            regular,
            plastic,
            apex,
            compression,
            extension,
        }
    }

    /// The lanes of `x` as f64 (exact), inside the kernel's build.
    #[inline(always)]
    fn eight(x: F8) -> [f64; 8] {
        let [lo, hi] = x.halves();
        let (lo, hi) = (lo.to_array(), hi.to_array());
        [lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]]
    }
}
use eight_lanes::solve;

/// The sixteen-lane kernel (AVX-512 registers).
#[cfg(target_arch = "x86_64")]
mod sixteen_lanes {
    use super::*;
    use crate::mpm::fast::lanes::{
        D8, F16, M16, lanes_of_8, lanes_of_8_f32, store_lanes_8, store_lanes_16,
    };
    kernel!(
        F16, M16, D8, 16, 8,
        lanes_of_8, lanes_of_8_f32, store_lanes_8, store_lanes_16, join_d8, halves_d8, sixteen,
        solved -> [Solved; 2], split
    );

    /// Sixteen lanes of which one half takes Drucker–Prager's series and the other not:
    /// each half as the eight-lane kernel takes it, so that each lane has its bits.
    #[inline(always)]
    fn split(
        k: &Kernel,
        step: Step<'_, 16>,
        fe: &mut [DMat3; 16],
        tau: &mut [Mat3; 16],
        basis: &mut [DMat3; 16],
    ) -> [Solved; 2] {
        let (fe, tau, basis) = (
            fe.as_chunks_mut::<8>().0,
            tau.as_chunks_mut::<8>().0,
            basis.as_chunks_mut::<8>().0,
        );
        let c = step.c.as_chunks::<8>().0;
        let (dt, (fe0, fe1), (t0, t1), (b0, b1)) = (
            step.dt,
            fe.split_at_mut(1),
            tau.split_at_mut(1),
            basis.split_at_mut(1),
        );
        [
            eight_lanes::solve(
                k,
                Step { c: &c[0], dt },
                &mut fe0[0],
                &mut t0[0],
                &mut b0[0],
            ),
            eight_lanes::solve(
                k,
                Step { c: &c[1], dt },
                &mut fe1[0],
                &mut t1[0],
                &mut b1[0],
            ),
        ]
    }

    /// The bookings of sixteen lanes, as two of eight.
    #[inline(always)]
    fn solved((d, e): ([f64; 16], [f64; 16]), bits: [u16; 5]) -> [Solved; 2] {
        let half = |h: usize| {
            let [regular, plastic, apex, compression, extension] =
                bits.map(|b| (b >> (8 * h)) as u8);
            Solved {
                dissipation: d[8 * h..8 * h + 8].try_into().expect("eight"),
                plastic_strain: e[8 * h..8 * h + 8].try_into().expect("eight"),
                regular,
                plastic,
                apex,
                compression,
                extension,
            }
        };
        [half(0), half(1)]
    }

    /// The lanes of `x` as f64 (exact), inside the kernel's build.
    #[inline(always)]
    fn sixteen(x: F16) -> [f64; 16] {
        let [lo, hi] = x.halves();
        let mut o = [0.0; 16];
        o[..8].copy_from_slice(&lo.to_array());
        o[8..].copy_from_slice(&hi.to_array());
        o
    }

    /// Each of `m`, converted lane by lane ([`F16::join`]).
    #[inline(always)]
    fn join_d8(lo: &M3<D8>, hi: &M3<D8>) -> M3<F16> {
        let mut o = [[F16::default(); 3]; 3];
        for c in 0..3 {
            for r in 0..3 {
                o[c][r] = F16::join(lo[c][r], hi[c][r]);
            }
        }
        o
    }

    /// The two halves of `m` ([`F16::halves`]).
    #[inline(always)]
    fn halves_d8(m: &M3<F16>) -> [M3<D8>; 2] {
        let mut o = [[[D8::default(); 3]; 3]; 2];
        for c in 0..3 {
            for r in 0..3 {
                [o[0][c][r], o[1][c][r]] = m[c][r].halves();
            }
        }
        o
    }
}

/// [`constitutive::trial`] in lanes, `(I + Δt C) F_E` with the same products and sums in the same
/// order (glam's), so the same bits. Particle by particle, with the lanes put together
/// after, it took 14% of the kernel's samples (perf, 64³ bench) and 421 of its 3765
/// instructions.
#[inline(always)]
fn trial_lanes<T: Lane>(c: &M3<T>, dt: f64, fe: &M3<T>) -> M3<T> {
    let mut a = *c;
    for (k, col) in a.iter_mut().enumerate() {
        for (r, x) in col.iter_mut().enumerate() {
            // glam's `IDENTITY + C Δt`, the zeros added too (0 + −0 is +0).
            *x = T::splat(if k == r { 1.0 } else { 0.0 }) + *x * dt;
        }
    }
    mul(&a, fe)
}

/// `Gᵀ G − I`, the upper triangle (f64).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn shifted<T: Lane>(g: &M3<T>) -> M3<T> {
    let mut s: M3<T> = [[T::default(); 3]; 3];
    for i in 0..3 {
        for j in i..3 {
            let d = dot(g[i], g[j]);
            s[j][i] = if i == j { d - 1.0 } else { d };
        }
    }
    s
}

/// Drucker–Prager's update takes the logarithm's and the exponential's series
/// ([`ln_1p_sym`], [`exp_m1_sym`]) where the trial `F_E F_Eᵀ − I` and the plastic increment
/// are under this (Frobenius norm, which bounds the eigenvalues): the series' rest is then
/// under 1e-8 of the value (x⁶/7 and x⁵/720 relative), below f32's round-off. Sand's elastic
/// strains (1e-4 to a few 1e-2) are; the others take the eigen-solve.
const SERIES_BELOW: f64 = 1.0 / 16.0;

/// The results of Drucker–Prager's series update (`dp_series`, in the kernel), symmetric
/// matrices as [`Sym`]: τ (tension positive), `e^{ΔE} − I` of the plastic increment, each
/// lane's dissipation density and plastic strain increment `|ΔE|`, and masks: ΔE within
/// [`SERIES_BELOW`], plastic, returned to the apex.
struct Series<F: Lane> {
    tau: Sym<F>,
    expm1: Sym<F>,
    dissipation: F,
    plastic_strain: F,
    small: F::Mask,
    plastic: F::Mask,
    apex: F::Mask,
}

/// Drucker–Prager's return of a trial state (`dp_return`, in the kernel): which lanes are
/// plastic and which go to the apex, the new mean stress, the apex's, and the factor of the
/// deviatoric stress.
struct DpReturn<F: Lane> {
    plastic: F::Mask,
    to_apex: F::Mask,
    p_new: F,
    p_apex: F,
    ratio: F,
}

/// The moduli Drucker–Prager's return takes (`dp_return`): `Δγ = f / (3μ + B M M_ψ)`,
/// `q_new = q − 3μ Δγ`, `p_new = p + B M_ψ Δγ` (`constitutive::drucker_prager`), as lanes.
struct DpModuli<F> {
    denominator: F,
    three_mu: F,
    bulk_m_psi: F,
}

impl<F: Lane> DpModuli<F> {
    /// At constant moduli, worked out in f64 and rounded once.
    #[inline(always)]
    fn constant(bulk: f64, shear: f64, dp: &DruckerPrager) -> Self {
        Self {
            denominator: F::splat(3.0 * shear + bulk * dp.slope * dp.m_psi),
            three_mu: F::splat(3.0 * shear),
            bulk_m_psi: F::splat(bulk * dp.m_psi),
        }
    }

    /// At each lane's tangent moduli.
    #[inline(always)]
    fn tangent(bulk: F, shear: F, dp: &DruckerPrager) -> Self {
        let three_mu = shear * 3.0;
        Self {
            denominator: three_mu + bulk * (dp.slope * dp.m_psi),
            three_mu,
            bulk_m_psi: bulk * dp.m_psi,
        }
    }
}

/// The constants of linear Mohr–Coulomb's returns ([`LinearMc`]) as lanes: the same for
/// every lane at constant moduli, each lane's own at its tangent moduli (curves).
struct McLanes<F> {
    dn_a: [F; 3],
    j11: F,
    edges: [McEdge<F>; 2],
}

/// [`crate::mpm::constitutive::mohr_coulomb::Edge`] as lanes.
#[derive(Clone, Copy)]
struct McEdge<F> {
    dn_b: [F; 3],
    j12: F,
    j21: F,
    j22: F,
}

impl<F: Lane> McLanes<F> {
    #[inline(always)]
    fn constant(r: &LinearMc) -> Self {
        let s = F::splat;
        let edge = |e: &crate::mpm::constitutive::mohr_coulomb::Edge| McEdge {
            dn_b: e.dn_b.map(s),
            j12: s(e.j12),
            j21: s(e.j21),
            j22: s(e.j22),
        };
        Self {
            dn_a: r.dn_a.map(s),
            j11: s(r.j11),
            edges: [edge(&r.edges[0]), edge(&r.edges[1])],
        }
    }

    /// `bulk × unit[0] + shear × unit[1]`: every constant is linear in the two moduli.
    #[inline(always)]
    fn tangent(unit: &[LinearMc; 2], bulk: F, shear: F) -> Self {
        let [b, m] = unit;
        let mix = |x: f64, y: f64| bulk * x + shear * y;
        let mix3 = |x: [f64; 3], y: [f64; 3]| [mix(x[0], y[0]), mix(x[1], y[1]), mix(x[2], y[2])];
        let edge = |k: usize| {
            let (x, y) = (&b.edges[k], &m.edges[k]);
            McEdge {
                dn_b: mix3(x.dn_b, y.dn_b),
                j12: mix(x.j12, y.j12),
                j21: mix(x.j21, y.j21),
                j22: mix(x.j22, y.j22),
            }
        };
        Self {
            dn_a: mix3(b.dn_a, m.dn_a),
            j11: mix(b.j11, m.j11),
            edges: [edge(0), edge(1)],
        }
    }
}

/// The lanes where a symmetric matrix of Frobenius norm² `norm2` is under [`SERIES_BELOW`].
#[inline(always)]
fn series_holds<T: Lane>(norm2: T) -> T::Mask {
    norm2.lt(T::splat(SERIES_BELOW * SERIES_BELOW))
}

/// A symmetric 3×3 matrix of lanes by its entries xx, yy, zz, xy, xz, yz.
type Sym<T> = [T; 6];

/// `f + step` on the lanes of `keep`, `f` on the others: the returned F_E of the lanes that
/// flowed (the eigen path's and the series' alike).
#[inline(always)]
fn added_where<T: Lane>(keep: T::Mask, f: &M3<T>, step: &M3<T>) -> M3<T> {
    let mut out = *f;
    for c in 0..3 {
        for r in 0..3 {
            out[c][r] = T::select(keep, f[c][r] + step[c][r], f[c][r]);
        }
    }
    out
}

/// The six entries of the symmetric `m` (its upper triangle).
#[inline(always)]
fn sym_of<T: Lane>(m: &M3<T>) -> Sym<T> {
    [m[0][0], m[1][1], m[2][2], m[1][0], m[2][0], m[2][1]]
}

/// The symmetric matrix of `s`.
#[inline(always)]
fn sym_m3<T: Lane>(s: &Sym<T>) -> M3<T> {
    let [xx, yy, zz, xy, xz, yz] = *s;
    [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
}

/// `a : b`, both symmetric.
#[inline(always)]
fn sym_dot<T: Lane>(a: &Sym<T>, b: &Sym<T>) -> T {
    (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) + (a[3] * b[3] + a[4] * b[4] + a[5] * b[5]) * 2.0
}

/// `|a|²` (Frobenius).
#[inline(always)]
fn sym_norm2<T: Lane>(a: &Sym<T>) -> T {
    sym_dot(a, a)
}

/// `a b` of two symmetric matrices that commute (polynomials in one matrix: the product
/// is symmetric), its upper triangle.
#[inline(always)]
fn sym_mul<T: Lane>(a: &Sym<T>, b: &Sym<T>) -> Sym<T> {
    [
        a[0] * b[0] + a[3] * b[3] + a[4] * b[4],
        a[3] * b[3] + a[1] * b[1] + a[5] * b[5],
        a[4] * b[4] + a[5] * b[5] + a[2] * b[2],
        a[0] * b[3] + a[3] * b[1] + a[4] * b[5],
        a[0] * b[4] + a[3] * b[5] + a[4] * b[2],
        a[3] * b[4] + a[1] * b[5] + a[5] * b[2],
    ]
}

/// `x (c I + t)`, a step of Horner's rule in the matrix x.
#[inline(always)]
fn horner<T: Lane>(x: &Sym<T>, c: f64, t: Sym<T>) -> Sym<T> {
    let [a, b, d, e, f, g] = t;
    sym_mul(x, &[a + c, b + c, d + c, e, f, g])
}

/// `x` with the entries under 1e-18 zero: the series' products of them would come out
/// subnormal (a microcode assist each) and add nothing (as [`F8::ln_1p_series`]).
#[inline(always)]
fn flushed<T: Lane>(x: &Sym<T>) -> Sym<T> {
    let mut o = *x;
    for v in &mut o {
        *v = T::select(v.abs().lt(T::splat(1e-18)), T::splat(0.0), *v);
    }
    o
}

/// `x + x y`, the series' sum with its small correction `x y` rounded, not `x`.
#[inline(always)]
fn plus_times<T: Lane>(x: &Sym<T>, xs: &Sym<T>, y: &Sym<T>) -> Sym<T> {
    let xy = sym_mul(xs, y);
    let mut o = *x;
    for i in 0..6 {
        o[i] = x[i] + xy[i];
    }
    o
}

/// `ln(I + x)` of a symmetric x with eigenvalues under [`SERIES_BELOW`], by its series to
/// x⁶ (the matrix form of [`F8::ln_1p_series`]): `x + x y`, `y = x (−½ + x (⅓ + x (−¼ +
/// x (⅕ − x/6))))`.
#[inline(always)]
fn ln_1p_sym<T: Lane>(x: Sym<T>) -> Sym<T> {
    sym_series(x, [-0.5, 1.0 / 3.0, -0.25, 0.2, -1.0 / 6.0])
}

/// `e^x − I` of a symmetric x with eigenvalues under [`SERIES_BELOW`], by its series to x⁵
/// (as [`F8::exp_m1_series`]): `x + x y`, `y = x (½ + x (⅙ + x (1/24 + x/120)))`.
#[inline(always)]
fn exp_m1_sym<T: Lane>(x: Sym<T>) -> Sym<T> {
    sym_series(x, [0.5, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0])
}

/// `x + x y` with `y = x (c₀ + x (c₁ + … + x c_last))` by Horner's rule in the (flushed)
/// matrix x: the series of [`ln_1p_sym`] and [`exp_m1_sym`] past their first term.
#[inline(always)]
fn sym_series<T: Lane, const N: usize>(x: Sym<T>, c: [f64; N]) -> Sym<T> {
    let xs = flushed(&x);
    let mut t = xs;
    for v in &mut t {
        *v = *v * c[N - 1];
    }
    for &c in c[..N - 1].iter().rev() {
        t = horner(&xs, c, t);
    }
    plus_times(&x, &xs, &t)
}

/// Lanes with `det f > 0`.
#[inline(always)]
fn positive_det<T: Lane>(f: &M3<T>) -> T::Mask {
    T::splat(0.0).lt(dot(f[0], cross(f[1], f[2])))
}

/// The next step's start basis: `V = B Q` orthonormalised (Gram–Schmidt, f64).
#[inline(always)]
fn renewed<T: Lane>(b: &M3<T>, q: &M3<T>) -> M3<T> {
    let v = mul(b, q);
    let b0 = scale(v[0], T::splat(1.0) / dot(v[0], v[0]).sqrt());
    let b1 = {
        let t = dot(b0, v[1]);
        let u = [
            v[1][0] - b0[0] * t,
            v[1][1] - b0[1] * t,
            v[1][2] - b0[2] * t,
        ];
        scale(u, T::splat(1.0) / dot(u, u).sqrt())
    };
    [b0, b1, cross(b0, b1)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpm::constitutive::Update;
    use crate::mpm::constitutive::tests::{differ, sand_psi as material};

    /// Each lane's update from `fe` stepped by `step` and its renewed basis, if the kernel
    /// finished it (`run`: [`update`] or the plain build); a lane handed back has its trial
    /// F_E, the bits of the scalar `(I + Δt C) F_E`, and its basis left as it was.
    fn taken(
        run: impl Fn(Step<'_>, &mut [DMat3; L], &mut [Mat3; L], &mut [DMat3; L]) -> Solved,
        step: Step<'_>,
        fe: &[DMat3; L],
        start: &[DMat3; L],
    ) -> [Option<(Update, DMat3)>; L] {
        let (mut f, mut tau, mut basis) = (*fe, [Mat3::ZERO; L], *start);
        let solved = run(step, &mut f, &mut tau, &mut basis);
        std::array::from_fn(|l| {
            let Some(b) = solved.booked(l) else {
                let trial = crate::mpm::constitutive::trial(step.c[l], step.dt, fe[l]);
                let bits = |m: DMat3| m.to_cols_array().map(f64::to_bits);
                assert_eq!(bits(f[l]), bits(trial));
                assert_eq!(basis[l].to_cols_array(), start[l].to_cols_array());
                return None;
            };
            let u = Update {
                fe: f[l],
                tau: tau[l].as_dmat3(),
                dissipation_jm3: b.dissipation_jm3,
                plastic_strain: b.plastic_strain,
                case: b.case,
            };
            Some((u, basis[l]))
        })
    }
    use glam::DVec3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashMap;

    /// Random trial F_E: stretches from sand's (1e-4) to far beyond (0.3), some degenerate.
    fn trial(rng: &mut ChaCha8Rng) -> DMat3 {
        if rng.random_range(0..20) == 0 {
            return DMat3::from_diagonal(DVec3::new(1.0, 1.0, rng.random_range(-1.0..1e-5)));
        }
        let size = 10f64.powf(rng.random_range(-4.0..-0.5));
        near_identity(rng, size)
    }

    /// The Frobenius norm of `m` (the series' measure, `SERIES_BELOW`).
    fn frobenius(m: DMat3) -> f64 {
        m.to_cols_array().iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    /// I plus entries of up to `size`, with a positive determinant.
    fn near_identity(rng: &mut ChaCha8Rng, size: f64) -> DMat3 {
        loop {
            let g = DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-size..size)));
            let f = DMat3::IDENTITY + g;
            if f.determinant() > 0.0 {
                return f;
            }
        }
    }

    /// Sand's materials for the kernel's tests: both surfaces, with and without cohesion
    /// and dilatancy, at constant moduli and with a fitted card's curves; and F with b = 1
    /// (Mohr–Coulomb, which the kernel takes as such).
    fn materials() -> Vec<crate::mpm::Material> {
        let curves = |m: crate::mpm::Material| {
            crate::mpm::Material::new(
                m.density_kgm3(),
                fitted_curves(),
                *m.surface(),
                m.dilatancy_angle_deg(),
            )
        };
        let f = |a: f64, tension_pa: f64| Surface::NonlinearMc {
            a,
            tension_pa,
            exponent: 1.0,
        };
        let f_curved = |a: f64, tension_pa: f64| Surface::NonlinearMc {
            a,
            tension_pa,
            exponent: 0.8,
        };
        vec![
            material(Surface::matched_drucker_prager(30.0, 0.0), 0.0),
            material(Surface::matched_drucker_prager(35.0, 2e4), 10.0),
            material(
                Surface::MohrCoulomb {
                    friction_angle_deg: 30.0,
                    cohesion_pa: 0.0,
                },
                0.0,
            ),
            material(
                Surface::MohrCoulomb {
                    friction_angle_deg: 40.0,
                    cohesion_pa: 5e4,
                },
                20.0,
            ),
            material(f(0.47, 0.0), 0.0),
            material(f(0.8, 2e4), 10.0),
            curves(material(Surface::matched_drucker_prager(25.0, 0.0), 0.0)),
            curves(material(Surface::matched_drucker_prager(35.0, 2e4), 10.0)),
            curves(material(
                Surface::MohrCoulomb {
                    friction_angle_deg: 25.0,
                    cohesion_pa: 0.0,
                },
                0.0,
            )),
            curves(material(
                Surface::MohrCoulomb {
                    friction_angle_deg: 40.0,
                    cohesion_pa: 5e4,
                },
                20.0,
            )),
            curves(material(f(0.47, 0.0), 0.0)),
            // F at b < 1 (its envelope tabulated), without dilatancy.
            material(f_curved(2.55, 0.0), 0.0),
            curves(material(f_curved(20.0, 1e4), 0.0)),
        ]
    }

    /// How much the inverse of the elastic law multiplies relative round-off in the stress:
    /// the largest ratio of secant to tangent modulus over the curves (1 at constant moduli;
    /// the demo's curves: 2.8, where the shear curve softens from 8.0 to 1.2 MPa).
    fn conditioning(elastic: &Elastic) -> f64 {
        let Elastic::Curves { bulk, shear } = elastic else {
            return 1.0;
        };
        let worst = |c: &crate::material::Curve| {
            let last = c.strain.iter().fold(0f64, |a, x| a.max(x.abs()));
            (1..=1000)
                .map(|i| {
                    let x = 2.0 * last * i as f64 / 1000.0;
                    c.integral(x) / (x * c.at(x))
                })
                .fold(1f64, f64::max)
        };
        worst(bulk).max(worst(shear))
    }

    /// The elasticity curves `sandhom demo` fitted to 300 spheres (the tests' fitted card).
    fn fitted_curves() -> Elastic {
        let path = std::path::Path::new("tests/fixtures/demo_fitted_card.toml");
        let text = include_str!("../../../tests/fixtures/demo_fitted_card.toml");
        let card = crate::material::MaterialCard::parse(path, text).expect("the fixture card");
        Elastic::from_card(&card.elasticity)
    }

    /// A start basis near the identity (a rotation of up to about 0.17 rad).
    fn start(rng: &mut ChaCha8Rng) -> DMat3 {
        DMat3::from_quat(glam::DQuat::from_scaled_axis(DVec3::new(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
        )))
    }

    /// The kernel's lanes are the scalar update (f64 throughout, the eigen-solve to
    /// round-off) to the kernel's f32 digits, for every case of both surfaces — Mohr–Coulomb's
    /// plane, edges and apex — and hand back only the degenerate stretches.
    ///
    /// f32 carries about 7 digits of the trial state (u = 6e-8), so the bounds are relative
    /// to the trial's size: τ within 1e-5 of the trial stress (its largest principal value,
    /// at least 1 kPa); the returned F_E within 2e-6 of the plastic step `|F_E − F_trial|` plus
    /// the trial strain; the dissipation and the plastic strain increment within 2e-5 of
    /// their size plus a tenth of the trial's (a plastic increment is the difference of two
    /// stresses of the trial's size); the basis orthonormal to f64's round-off and
    /// diagonalising `F_Eᵀ F_E` to 1e-5 of its distance from the identity (plus twice
    /// [`JACOBI_FLOOR`]). The largest share of its bound each took (seed 5): τ 0.20, F_E
    /// 0.37, dissipation 0.38, plastic strain 0.26, off-diagonal 0.34. The case may
    /// differ only where the trial lies within f32's round-off of a boundary between two
    /// returns, which agree there (the return is continuous): at most 1 lane in 1,000.
    #[test]
    fn the_lanes_are_the_scalar_update_to_f32() {
        if cfg!(target_arch = "x86_64") && !crate::math::has_avx2() {
            // The kernel runs in its AVX2 builds only; without them (or with
            // SANDHOM_SIMD=plain) every particle takes the scalar update it is tested against.
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut cases: HashMap<String, usize> = HashMap::new();
        let (mut lanes, mut other_case) = (0usize, 0usize);
        let mut worst = [0.0f64; 5];
        for m in materials() {
            let k = Kernel::of(m.elastic(), m.surface(), m.angles())
                .expect("constant moduli or curves, DP, MC or F at b = 1");
            let conditioning = conditioning(m.elastic());
            for _ in 0..1500 {
                // One group in eight of sand's elastic strains, and three in eight of its
                // strains up to yield and past it (where Drucker–Prager takes the series).
                let group = rng.random_range(0..8);
                let fe: [DMat3; L] = std::array::from_fn(|_| match group {
                    0 => near_identity(&mut rng, 1e-6),
                    1..4 => {
                        let size = 10f64.powf(rng.random_range(-4.0..-2.2));
                        near_identity(&mut rng, size)
                    }
                    _ => trial(&mut rng),
                });
                let start: [DMat3; L] = std::array::from_fn(|_| start(&mut rng));
                let solved = taken(
                    |st, f, t, b| {
                        let mut out = Solved::default();
                        assert!(update(&k, st, f, t, b, &mut out), "AVX2 or not x86-64");
                        out
                    },
                    Step::NONE,
                    &fe,
                    &start,
                );
                let mut elastic = 0;
                for l in 0..L {
                    let mut b = start[l];
                    let scalar = crate::mpm::constitutive::update_from(&m, fe[l], &mut b);
                    let Some((u, basis)) = solved[l] else {
                        let (w, _) = crate::math::sym_eigen(fe[l].transpose() * fe[l]);
                        let degenerate = w.iter().any(|&w| w <= 1.1 * TINY_STRETCH2_F32 as f64)
                            || fe[l].determinant() <= 0.0;
                        if degenerate {
                            *cases.entry("handed back".into()).or_default() += 1;
                            continue;
                        }
                        // F's edges, and centres at or past the tensile point or outside
                        // its table (with a margin for f32's rounding of the centre).
                        let Yield::Envelope { tension_pa, .. } = k.surface else {
                            panic!("handed back: {:?}, σ² {w:?}", scalar.case);
                        };
                        let s = m.elastic().stress(w.map(|w| -0.5 * w.ln()));
                        let s = crate::material::Principal::sorted(s);
                        let x = 0.5 * (s.s1 + s.s3) + tension_pa;
                        let edge =
                            matches!(scalar.case, Case::EdgeCompression | Case::EdgeExtension);
                        let off_table =
                            !(1.01 * super::LOWEST_PA..=0.99 * super::HIGHEST_PA).contains(&x);
                        assert!(
                            edge || off_table,
                            "F handed back: {:?} at m + T = {x}",
                            scalar.case
                        );
                        *cases.entry("F handed back".into()).or_default() += 1;
                        continue;
                    };
                    lanes += 1;
                    // Drucker–Prager's series leaves the basis as it was (the whole group's,
                    // its strains all under SERIES_BELOW); the eigen-solve renews it: then
                    // orthonormal, and the eigenvectors of F_Eᵀ F_E.
                    let series = basis.to_cols_array() == start[l].to_cols_array();
                    if series {
                        assert!(matches!(k.surface, Yield::DruckerPrager(_)));
                        let m = fe[l] * fe[l].transpose() - DMat3::IDENTITY;
                        let norm = frobenius(m);
                        assert!(norm < 1.001 * SERIES_BELOW, "series at |m| {norm}");
                        *cases
                            .entry(format!("series {:?}", scalar.case))
                            .or_default() += 1;
                    } else {
                        assert!(differ(basis.transpose() * basis, DMat3::IDENTITY) < 1e-14);
                        assert!((basis.determinant() - 1.0).abs() < 1e-14);
                        let s = fe[l].transpose() * fe[l] - DMat3::IDENTITY;
                        let d = basis.transpose() * s * basis;
                        let off = d.x_axis.y.abs() + d.x_axis.z.abs() + d.y_axis.z.abs();
                        let size = s.to_cols_array().iter().fold(0f64, |a, x| a.max(x.abs()));
                        worst[0] = worst[0].max(off / (1e-5 * size + 2.0 * JACOBI_FLOOR));
                        assert!(
                            off <= 1e-5 * size + 2.0 * JACOBI_FLOOR,
                            "off-diagonal {off:e} of {size:e}"
                        );
                    }
                    // The trial stress's size: f32 carries the trial strain's digits.
                    let (w, _) = crate::math::sym_eigen(fe[l].transpose() * fe[l]);
                    let e = w.map(|w| 0.5 * w.ln());
                    let scale = (m.elastic().stress(e.map(|e| -e)).iter())
                        .fold(1e3f64, |a, s| a.max(s.abs()));
                    worst[1] = worst[1].max(differ(u.tau, scalar.tau) / (1e-5 * scale));
                    assert!(
                        differ(u.tau, scalar.tau) <= 1e-5 * scale,
                        "{} vs {} ({:?}, {:?}), F = {:?}, start {:?}",
                        u.tau,
                        scalar.tau,
                        u.case,
                        scalar.case,
                        fe[l].to_cols_array(),
                        start[l].to_cols_array()
                    );
                    // F_E moves by the plastic strain increment, an f32 difference of
                    // strains of the trial's size, the returned one from a stress by the
                    // inverse of the elastic law, which multiplies the relative round-off
                    // by the law's conditioning (secant over tangent modulus).
                    let e_max = e.iter().fold(0f64, |a, e| a.max(e.abs())) * conditioning;
                    let step = differ(scalar.fe, fe[l]) + e_max;
                    worst[2] = worst[2].max(differ(u.fe, scalar.fe) / (1e-9 + 2e-6 * step));
                    assert!(
                        differ(u.fe, scalar.fe) <= 1e-9 + 2e-6 * step,
                        "{} vs {}",
                        u.fe,
                        scalar.fe
                    );
                    // The dissipation and the plastic strain increment, within 2e-5 of
                    // their size and 2e-6 of the trial strain's (times the trial stress).
                    let d = scalar.dissipation_jm3.abs() + scale * e_max * 0.1;
                    worst[3] = worst[3]
                        .max((u.dissipation_jm3 - scalar.dissipation_jm3).abs() / (2e-5 * d));
                    assert!((u.dissipation_jm3 - scalar.dissipation_jm3).abs() <= 2e-5 * d);
                    let p = scalar.plastic_strain + e_max * 0.1;
                    worst[4] =
                        worst[4].max((u.plastic_strain - scalar.plastic_strain).abs() / (2e-5 * p));
                    assert!(
                        (u.plastic_strain - scalar.plastic_strain).abs() <= 2e-5 * p,
                        "{:?}: plastic strain {} vs {} ({:?}, {:?}), trial strain {e_max}",
                        m.surface(),
                        u.plastic_strain,
                        scalar.plastic_strain,
                        u.case,
                        scalar.case
                    );
                    if u.case != scalar.case {
                        other_case += 1;
                        *cases
                            .entry(format!("{:?} for {:?}", u.case, scalar.case))
                            .or_default() += 1;
                    }
                    *cases.entry(format!("{:?}", u.case)).or_default() += 1;
                    elastic += usize::from(u.case == Case::Elastic);
                }
                if elastic == L {
                    // The kernel's short cut (no exponentials).
                    *cases.entry("all eight elastic".into()).or_default() += 1;
                }
            }
        }
        println!(
            "{cases:?}\nthe bounds' largest shares (off, tau, fe, dissipation, plastic strain): {worst:?}"
        );
        assert!(
            other_case * 1000 <= lanes,
            "{other_case} of {lanes} took another case"
        );
        for c in [
            "all eight elastic",
            "Elastic",
            "Plane",
            "EdgeCompression",
            "EdgeExtension",
            "Apex",
            "handed back",
            "series Elastic",
            "series Plane",
            "series Apex",
        ] {
            assert!(cases.get(c).copied().unwrap_or(0) > 100, "{c}: {cases:?}");
        }
    }

    /// The AVX2 build, and the AVX2 build with AVX-512VL's registers where the processor
    /// has them, give the plain build's bits (the f64 halves in SSE2; on x86-64 the F8 lanes
    /// are AVX intrinsics in both, not inlined in the plain build); [`update`] takes one of
    /// the two.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_and_avx512_lanes_are_the_plain_ones() {
        if !crate::math::has_avx2() {
            return;
        }
        type Build =
            fn(&Kernel, Step<'_>, &mut [DMat3; L], &mut [Mat3; L], &mut [DMat3; L], &mut Solved);
        let mut builds: Vec<(&str, Build)> = vec![("avx2", |k, st, f, t, b, out| {
            // SAFETY: the processor has AVX2 (checked above).
            unsafe { solve_avx2(k, st, f, t, b, out) }
        })];
        if crate::math::has_avx512vl() {
            builds.push(("avx512", |k, st, f, t, b, out| {
                // SAFETY: the processor has AVX2 and AVX-512F/VL (checked above).
                unsafe { solve_avx512(k, st, f, t, b, out) }
            }));
        }
        builds.push(("update", |k, st, f, t, b, out| {
            assert!(update(k, st, f, t, b, out))
        }));
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for m in materials() {
            let k = Kernel::of(m.elastic(), m.surface(), m.angles()).unwrap();
            for _ in 0..1000 {
                let fe: [DMat3; L] = std::array::from_fn(|_| trial(&mut rng));
                let start: [DMat3; L] = std::array::from_fn(|_| start(&mut rng));
                // A step of the size of the bench's (|C| up to 30/s, Δt 3e-4 s).
                let c: [Mat3; L] = std::array::from_fn(|_| {
                    Mat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-30.0..30.0)))
                });
                let step = Step { c: &c, dt: 3e-4 };
                let plain = taken(|st, f, t, b| solve(&k, st, f, t, b), step, &fe, &start);
                // Bitwise (NaN-free: compare the bits).
                let bits = |u: Option<(Update, DMat3)>| {
                    u.map(|(u, b)| {
                        (
                            u.fe.to_cols_array().map(f64::to_bits),
                            u.tau.to_cols_array().map(f64::to_bits),
                            u.dissipation_jm3.to_bits(),
                            u.plastic_strain.to_bits(),
                            u.case,
                            b.to_cols_array().map(f64::to_bits),
                        )
                    })
                };
                for (name, build) in &builds {
                    let wide = taken(
                        |st, f, t, b| {
                            let mut out = Solved::default();
                            build(&k, st, f, t, b, &mut out);
                            out
                        },
                        step,
                        &fe,
                        &start,
                    );
                    for l in 0..L {
                        assert_eq!(bits(wide[l]), bits(plain[l]), "{name}, lane {l}");
                    }
                }
            }
        }
    }

    /// The matrix series of Drucker–Prager's update, `ln(I + x)` and `e^x − I`, are the
    /// functions of the eigenvalues (f64) to f32's round-off of |x| (1e-7 |x|), for symmetric x with
    /// eigenvalues up to [`SERIES_BELOW`] (Frobenius norms from 1e-20 to it): a coefficient
    /// off by a few per cent in the series' last terms shows at the largest x.
    #[test]
    fn the_matrix_series_are_the_functions_of_the_eigenvalues() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut worst = [0.0f64; 2];
        for _ in 0..2000 {
            let x: [DMat3; L] = std::array::from_fn(|_| {
                let a =
                    DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-1.0..1.0)));
                let a = a + a.transpose();
                let norm = frobenius(a);
                let size = match rng.random_range(0..4) {
                    0 => SERIES_BELOW * rng.random_range(0.9..0.999),
                    _ => 10f64.powf(rng.random_range(-20.0..-1.2)),
                };
                // Rounded to f32, as the kernel's input is.
                let m = a * (size / norm);
                DMat3::from_cols_array(&m.to_cols_array().map(|v| v as f32 as f64))
            });
            let lanes =
                |i: usize, j: usize| F8::from_array(std::array::from_fn(|l| x[l].col(j)[i] as f32));
            let sym: Sym<F8> = [
                lanes(0, 0),
                lanes(1, 1),
                lanes(2, 2),
                lanes(0, 1),
                lanes(0, 2),
                lanes(1, 2),
            ];
            for (n, (series, f)) in [
                (ln_1p_sym(sym), f64::ln_1p as fn(f64) -> f64),
                (exp_m1_sym(sym), f64::exp_m1),
            ]
            .into_iter()
            .enumerate()
            {
                let got = sym_m3(&series).map(|c| c.map(F8::to_array));
                for l in 0..L {
                    let (w, v) = crate::math::sym_eigen(x[l]);
                    let exact = v * DMat3::from_diagonal(w.map(f).into()) * v.transpose();
                    let norm = frobenius(x[l]);
                    let mut err = 0f64;
                    for (c, col) in got.iter().enumerate() {
                        for (r, v) in col.iter().enumerate() {
                            err = err.max((v[l] as f64 - exact.col(c)[r]).abs());
                        }
                    }
                    let bound = 1e-7 * norm;
                    worst[n] = worst[n].max(err / bound);
                    assert!(err <= bound, "series {n}: error {err:e} at |x| {norm:e}");
                }
            }
        }
        println!("the bounds' largest shares (ln, exp): {worst:?}");
    }

    /// The sixteen-lane build gives each lane the bits of the eight-lane kernel on its half,
    /// bookings included, on groups whose halves take the logarithm's series in one half and
    /// not the other, and with lanes handed back.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_sixteen_lanes_are_two_eights() {
        if !(crate::math::has_avx2() && crate::math::has_avx512vl()) {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut mixed = 0;
        for m in materials() {
            let k = Kernel::of(m.elastic(), m.surface(), m.angles()).unwrap();
            for _ in 0..500 {
                // Each half small strains (the series) or any (`trial`, some degenerate).
                let small = [rng.random_bool(0.5), rng.random_bool(0.5)];
                mixed += usize::from(small[0] != small[1]);
                let fe: [DMat3; 16] = std::array::from_fn(|l| match small[l / 8] {
                    true => near_identity(&mut rng, 1e-3),
                    false => trial(&mut rng),
                });
                let basis: [DMat3; 16] = std::array::from_fn(|_| start(&mut rng));
                let c: [Mat3; 16] = std::array::from_fn(|_| {
                    Mat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-30.0..30.0)))
                });
                let (mut f16, mut t16, mut b16) = (fe, [Mat3::ZERO; 16], basis);
                let mut out16 = [Solved::default(), Solved::default()];
                let step = Step { c: &c, dt: 3e-4 };
                assert!(update16(&k, step, &mut f16, &mut t16, &mut b16, &mut out16));
                for h in 0..2 {
                    let at =
                        |a: &[DMat3; 16]| -> [DMat3; 8] { a[8 * h..8 * h + 8].try_into().unwrap() };
                    let (mut f8, mut t8, mut b8) = (at(&fe), [Mat3::ZERO; 8], at(&basis));
                    let mut out8 = Solved::default();
                    let c8: [Mat3; 8] = c[8 * h..8 * h + 8].try_into().unwrap();
                    let step = Step { c: &c8, dt: 3e-4 };
                    assert!(update(&k, step, &mut f8, &mut t8, &mut b8, &mut out8));
                    let bits = |m: &[DMat3]| -> Vec<u64> {
                        m.iter()
                            .flat_map(|m| m.to_cols_array().map(f64::to_bits))
                            .collect()
                    };
                    let bits32 = |m: &[Mat3]| -> Vec<u32> {
                        m.iter()
                            .flat_map(|m| m.to_cols_array().map(f32::to_bits))
                            .collect()
                    };
                    let r = 8 * h..8 * h + 8;
                    assert_eq!(bits(&f16[r.clone()]), bits(&f8), "F_E, half {h}");
                    assert_eq!(bits(&b16[r.clone()]), bits(&b8), "basis, half {h}");
                    assert_eq!(bits32(&t16[r]), bits32(&t8), "tau, half {h}");
                    let o = &out16[h];
                    let masks =
                        |o: &Solved| [o.regular, o.plastic, o.apex, o.compression, o.extension];
                    assert_eq!(masks(o), masks(&out8), "bookings, half {h}");
                    let sums = |o: &Solved| {
                        o.sums()
                            .0
                            .into_iter()
                            .chain(o.sums().1)
                            .map(f64::to_bits)
                            .collect::<Vec<_>>()
                    };
                    assert_eq!(sums(o), sums(&out8), "sums, half {h}");
                }
            }
        }
        assert!(mixed > 500, "{mixed} groups with one half on the series");
    }

    /// Materials the kernel does not cover run the scalar update: F with dilatancy, or with
    /// b = ½ (its vertical envelope at −T); F at ½ < b < 1 without dilatancy has a kernel.
    #[test]
    fn f_with_dilatancy_or_b_one_half_has_no_kernel() {
        let f = |b: f64, psi: f64| {
            let surface = Surface::NonlinearMc {
                a: 1.0,
                tension_pa: 1e3,
                exponent: b,
            };
            let m = material(surface, psi);
            Kernel::of(m.elastic(), m.surface(), m.angles()).is_some()
        };
        assert!(f(0.8, 0.0));
        assert!(!f(0.8, 10.0));
        assert!(!f(0.5, 0.0));
        assert!(f(1.0, 10.0), "b = 1 is Mohr-Coulomb, dilatancy or not");
    }
}
