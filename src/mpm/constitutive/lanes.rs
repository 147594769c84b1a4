//! The constitutive update of four particles side by side, for the materials scenes use most:
//! constant moduli with a Drucker–Prager or a Mohr–Coulomb surface.
//!
//! The same update as [`super::update_given`] (the module doc of [`super`]: Hencky strains
//! `ε = ½ ln σ²` from the eigen-decomposition of `F_Eᵀ F_E`, trial stress, return, and τ and
//! F_E rebuilt in `A = F_E V` without forming U), written branch-free over [`F4`] lanes, with
//! lane-wise `ln` and `exp` ([`F4::ln`], [`F4::exp`]) instead of libm's calls:
//!
//! - every lane: the renewed basis, the trial stress `s = B e_v 1 + 2μ d` (compression
//!   positive), the yield test, τ = `A diag(τ_i / σ_i²) Aᵀ`;
//! - Drucker–Prager's radial return and its apex, every lane (selects, no branch);
//! - Mohr–Coulomb's return, every lane: the major, middle and minor stress picked by masks
//!   (the scalar return's order, ties included); the main plane, then the edge it crossed,
//!   whose two active planes are one 2×2 linear solve for linear Mohr–Coulomb (constant
//!   Jacobian, [`LinearMc`]), then the apex, each accepted where the scalar return accepts it;
//! - a returned F_E as `A diag(e^{Δe_i}) Vᵀ`: with `Δe = e_tr − e_new` (the plastic strain
//!   increment), `e^{ε_new,i} / σ_i = e^{Δe_i}`, so no square root of σ².
//!
//! A lane the kernel does not finish goes back to the caller (`None`), which runs the scalar
//! update on it: degenerate stretches ([`super::TINY_STRETCH2`]), which take the explicit SVD.
//! The results agree with the scalar update to round-off (test), not bit for bit: the scalar
//! update divides `S(‖d‖)/‖d‖` for the shear term and takes libm's logarithm.

use glam::DMat3;

use super::return_map::LinearMc;
use super::{Booked, Case, EIGEN_TOLERANCE_MPM, Elastic, Material, TINY_STRETCH2};
use crate::fit::Surface;
use crate::math::lanes::{
    F4, M3, M4, V3, cross, dot, lane, lanes_of, mul, sandwich, scale, transpose,
};
use crate::math::{EIGEN_LANES, sym_eigen_f4};

const L: usize = EIGEN_LANES;
const _: () = assert!(L == 4, "the lane kernel is written for F4");

/// What the kernel needs of a material it applies to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Kernel {
    bulk: f64,
    shear: f64,
    surface: Yield,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Yield {
    /// `q − slope p − cohesion`; `m_psi` the potential's slope 6 sin ψ / (3 − sin ψ);
    /// `apex` the apex's mean stress (compression positive) if there is one.
    DruckerPrager {
        slope: f64,
        cohesion_pa: f64,
        m_psi: f64,
        apex: Option<f64>,
    },
    /// `(s1 − s3) − 2 c cos φ − (s1 + s3) sin φ`, and the constants of its returns
    /// (linear: each is one linear solve).
    MohrCoulomb {
        two_c_cos: f64,
        sin: f64,
        returns: LinearMc,
        apex: Option<f64>,
    },
}

impl Kernel {
    /// The kernel of `m`, if it applies.
    pub(super) fn of(m: &Material) -> Option<Self> {
        let Elastic::Constant { bulk_pa, shear_pa } = m.elastic else {
            return None;
        };
        let surface = match m.surface {
            Surface::DruckerPrager { slope, cohesion_pa } => {
                let sp = m.angles.sin_psi;
                Yield::DruckerPrager {
                    slope,
                    cohesion_pa,
                    m_psi: 6.0 * sp / (3.0 - sp),
                    apex: m.angles.apex_pa,
                }
            }
            Surface::MohrCoulomb { cohesion_pa, .. } => {
                let (sin, cos) = m.angles.mohr_coulomb;
                Yield::MohrCoulomb {
                    two_c_cos: 2.0 * cohesion_pa * cos,
                    sin,
                    returns: LinearMc::of(bulk_pa, shear_pa, &m.angles),
                    apex: m.angles.apex_pa,
                }
            }
            Surface::NonlinearMc { .. } => return None,
        };
        Some(Self {
            bulk: bulk_pa,
            shear: shear_pa,
            surface,
        })
    }
}

/// What [`update`] gives four particles, in lanes: their eigen-decompositions `(σ², V)` of
/// `F_Eᵀ F_E` and, with a kernel, their updates ([`Solved::write`]).
///
/// Lanes, not four [`Update`]s, because the target-feature build stores them as vectors: when
/// it took each lane's matrices apart itself, the compiler did the arithmetic that made them
/// lane by lane in scalar code (the exponentials, F_E and the renewed basis: 531 scalar
/// arithmetic instructions in the build, 71 with the lanes stored whole).
pub(super) struct Solved {
    w: V3,
    v: M3,
    updated: Option<Updated>,
}

struct Updated {
    fe: M3,
    tau: M3,
    basis: M3,
    dissipation: F4,
    plastic_strain: F4,
    /// Lanes the kernel finished (not degenerate).
    regular: M4,
    plastic: M4,
    apex: M4,
    compression: M4,
    extension: M4,
}

impl Solved {
    /// Lane `l`'s eigen-decomposition.
    pub fn eigen(&self, l: usize) -> ([f64; 3], DMat3) {
        (
            [self.w[0].0[l], self.w[1].0[l], self.w[2].0[l]],
            lane(&self.v, l),
        )
    }

    /// Lane `l`'s update written to the particle's state: the returned F_E to `fe`, τ to
    /// `tau`, the renewed basis (the normalised V, as the scalar update renews it) to
    /// `basis`; or `None`, nothing written, where the caller must run the scalar update.
    #[inline(always)]
    pub fn write(
        &self,
        l: usize,
        fe: &mut DMat3,
        tau: &mut DMat3,
        basis: &mut DMat3,
    ) -> Option<Booked> {
        let u = self.updated.as_ref()?;
        if !u.regular.lane(l) {
            return None;
        }
        write_lane(&u.fe, l, fe);
        write_lane(&u.tau, l, tau);
        write_lane(&u.basis, l, basis);
        let case = if !u.plastic.lane(l) {
            Case::Elastic
        } else if u.apex.lane(l) {
            Case::Apex
        } else if u.compression.lane(l) {
            Case::EdgeCompression
        } else if u.extension.lane(l) {
            Case::EdgeExtension
        } else {
            Case::Plane
        };
        Some(Booked {
            dissipation_jm3: u.dissipation.0[l],
            plastic_strain: u.plastic_strain.0[l],
            case,
        })
    }
}

/// Lane `l` of `m` into `to`, entry by entry.
#[inline(always)]
fn write_lane(m: &M3, l: usize, to: &mut DMat3) {
    for (c, col) in [&mut to.x_axis, &mut to.y_axis, &mut to.z_axis]
        .into_iter()
        .enumerate()
    {
        (col.x, col.y, col.z) = (m[c][0].0[l], m[c][1].0[l], m[c][2].0[l]);
    }
}

/// The eigen-solves of four particles' `F_Eᵀ F_E` from their trial F_E, started from `basis`
/// ([`sym_eigen_f4`]), then, with `kernel`, their updates. One target-feature build for both,
/// so the particles' state goes into lanes once.
pub(super) fn update(kernel: Option<Kernel>, fe: &[DMat3; L], basis: &[DMat3; L]) -> Solved {
    #[cfg(target_arch = "x86_64")]
    if crate::math::has_avx2() {
        #[target_feature(enable = "avx2")]
        fn avx2(kernel: Option<Kernel>, fe: &[DMat3; L], basis: &[DMat3; L]) -> Solved {
            solve(kernel, fe, basis)
        }
        // SAFETY: the processor has AVX2.
        return unsafe { avx2(kernel, fe, basis) };
    }
    solve(kernel, fe, basis)
}

#[inline(always)]
fn solve(kernel: Option<Kernel>, fe: &[DMat3; L], basis: &[DMat3; L]) -> Solved {
    let f = lanes_of(fe);
    let ftf = mul(&transpose(&f), &f);
    let (w, v) = sym_eigen_f4(&ftf, &lanes_of(basis), EIGEN_TOLERANCE_MPM);
    Solved {
        w,
        v,
        updated: kernel.map(|k| body(k, &f, w, &v)),
    }
}

/// The returned stresses of the lanes and which return each took.
struct Kinds {
    s_new: V3,
    plastic: M4,
    apex: M4,
    compression: M4,
    extension: M4,
}

/// The kernel proper: the updates of the lanes `f` (the trial F_E) from their
/// eigen-decompositions `(w, v)`.
#[inline(always)]
fn body(k: Kernel, f: &M3, w: V3, v: &M3) -> Updated {
    let (f, v) = (*f, *v);

    // The next step's start basis: V orthonormalised.
    let b0 = scale(v[0], 1.0 / dot(v[0], v[0]).sqrt());
    let b1 = {
        let t = dot(b0, v[1]);
        let u = [
            v[1][0] - b0[0] * t,
            v[1][1] - b0[1] * t,
            v[1][2] - b0[2] * t,
        ];
        scale(u, 1.0 / dot(u, u).sqrt())
    };
    let b2 = cross(b0, b1);

    let det = dot(f[0], cross(f[1], f[2]));
    let tiny = F4::splat(TINY_STRETCH2);
    let regular = tiny
        .lt(w[0])
        .and(tiny.lt(w[1]))
        .and(tiny.lt(w[2]))
        .and(F4::splat(0.0).lt(det));

    // Trial state, compression positive: e = −½ ln σ², s = B e_v + 2μ d.
    let e: V3 = [-0.5 * w[0].ln(), -0.5 * w[1].ln(), -0.5 * w[2].ln()];
    let ev = e[0] + e[1] + e[2];
    let third = ev * (1.0 / 3.0);
    let s_of = |x: F4| k.bulk * ev + 2.0 * k.shear * (x - third);
    let s: V3 = [s_of(e[0]), s_of(e[1]), s_of(e[2])];

    let kinds = match k.surface {
        Yield::DruckerPrager {
            slope,
            cohesion_pa,
            m_psi,
            apex,
        } => {
            let p = (s[0] + s[1] + s[2]) * (1.0 / 3.0);
            let (a, b, c) = (s[0] - s[1], s[1] - s[2], s[2] - s[0]);
            let q = (0.5 * (a * a + b * b + c * c)).sqrt();
            let yield_value = q - slope * p - cohesion_pa;
            let plastic = F4::splat(0.0).lt(yield_value);
            let dg = yield_value / (3.0 * k.shear + k.bulk * slope * m_psi);
            let q_new = q - 3.0 * k.shear * dg;
            let p_new = p + k.bulk * m_psi * dg;
            let past = match apex {
                Some(a) => p_new.lt(F4::splat(a)),
                None => M4::default(),
            };
            let to_apex = q_new.le(F4::splat(0.0)).or(past);
            let p_apex = apex.map_or(p_new, F4::splat);
            let ratio = q_new / q;
            let back = |x: F4| {
                let r = F4::select(to_apex, p_apex, p_new + ratio * (x - p));
                F4::select(plastic, r, x)
            };
            let s_new: V3 = [back(s[0]), back(s[1]), back(s[2])];
            Kinds {
                plastic,
                apex: plastic.and(to_apex),
                compression: M4::default(),
                extension: M4::default(),
                s_new,
            }
        }
        Yield::MohrCoulomb {
            two_c_cos,
            sin,
            returns: r,
            apex,
        } => {
            // Each lane's major, middle and minor stress as masks on the three components:
            // the descending order with ties in index order (the scalar return's).
            let (m01, m02, m12) = (s[1].le(s[0]), s[2].le(s[0]), s[2].le(s[1]));
            let (f0, f1) = (m01.and(m02), (!m01).and(m12));
            let first = [f0, f1, !f0.or(f1)];
            let (l1, l2) = ((!m12).and(m01), m02.and(m12));
            let last = [!l1.or(l2), l1, l2];
            let mid_of = |k: usize| !first[k].or(last[k]);
            let mid = [mid_of(0), mid_of(1), mid_of(2)];
            let pick = |m: [M4; 3]| F4::select(m[0], s[0], F4::select(m[1], s[1], s[2]));
            let (t1, t2, t3) = (pick(first), pick(mid), pick(last));
            let yield_of = |a: F4, c: F4| (a - c) - two_c_cos - (a + c) * sin;
            let fa = yield_of(t1, t3);
            let outside = F4::splat(0.0).lt(fa);
            let p_tr = (t1 + t2 + t3) * (1.0 / 3.0);
            let past = |a: F4, b: F4, c: F4| match apex {
                Some(x) => ((a + b + c) * (1.0 / 3.0)).lt(F4::splat(x - 1e-9 * x.abs().max(1.0))),
                None => M4::default(),
            };
            // 1. The main plane: valid if the order survives, on the surface, not past the apex.
            let dg = fa / r.j11;
            let dn = r.dn_a;
            let (p1, p2, p3) = (t1 - dg * dn[0], t2 - dg * dn[1], t3 - dg * dn[2]);
            let plane = p2
                .le(p1)
                .and(p3.le(p2))
                .and(
                    yield_of(p1, p3)
                        .abs()
                        .le(p_tr.abs().max(F4::splat(1e3)) * 1e-8),
                )
                .and(!past(p1, p2, p3));
            // 2. The edge it crossed (s1 = s2 in extension, s2 = s3 in compression), both planes
            // active: J (Δγ_a, Δγ_b) = (f_a, f_b) at the trial state.
            let extension = p1.lt(p2);
            let [ec, ee] = r.edges;
            let e_of = |c: f64, e: f64| F4::select(extension, F4::splat(e), F4::splat(c));
            let (j12, j21, j22) = (
                e_of(ec.j12, ee.j12),
                e_of(ec.j21, ee.j21),
                e_of(ec.j22, ee.j22),
            );
            let fb = F4::select(extension, yield_of(t2, t3), yield_of(t1, t2));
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
            let e1 = F4::select(extension, m12e, e1);
            let e2 = F4::select(extension, m12e, m23e);
            let e3 = F4::select(extension, e3, m23e);
            let slack = dg.abs() * -1e-12;
            let edge = slack.le(ga).and(slack.le(gb)).and(!past(e1, e2, e3));
            // 3. The apex.
            let a = apex.map_or(p_tr, F4::splat);
            let sorted =
                |plane_v: F4, edge_v: F4| F4::select(plane, plane_v, F4::select(edge, edge_v, a));
            let (n1, n2, n3) = (sorted(p1, e1), sorted(p2, e2), sorted(p3, e3));
            let back = |k: usize| {
                let v = F4::select(first[k], n1, F4::select(last[k], n3, n2));
                F4::select(outside, v, s[k])
            };
            let s_new: V3 = [back(0), back(1), back(2)];
            let corner = outside.and(!plane);
            Kinds {
                plastic: outside,
                apex: corner.and(!edge),
                compression: corner.and(edge).and(!extension),
                extension: corner.and(edge).and(extension),
                s_new,
            }
        }
    };

    let (s_new, plastic) = (kinds.s_new, kinds.plastic);
    // Plastic strain increment Δe = e_tr − C⁻¹ s_new (zero on elastic lanes).
    let pn = (s_new[0] + s_new[1] + s_new[2]) * (1.0 / 3.0);
    let (inv_3b, inv_2mu) = (1.0 / (3.0 * k.bulk), 1.0 / (2.0 * k.shear));
    let de_of = |e: F4, s: F4| {
        F4::select(
            plastic,
            e - (pn * inv_3b + (s - pn) * inv_2mu),
            F4::splat(0.0),
        )
    };
    let de: V3 = [
        de_of(e[0], s_new[0]),
        de_of(e[1], s_new[1]),
        de_of(e[2], s_new[2]),
    ];
    let dissipation = dot(s_new, de);
    let plastic_strain = dot(de, de).sqrt();

    // τ = A diag(τ_i / σ_i²) Aᵀ (tension positive), F_E = A diag(e^{Δe_i}) Vᵀ.
    let a = mul(&f, &v);
    let tau = sandwich(
        &a,
        [-s_new[0] / w[0], -s_new[1] / w[1], -s_new[2] / w[2]],
        &a,
    );
    let mut fe_out = f;
    // Elastic lanes keep the trial F_E; when all four do, the exponentials are not needed.
    if plastic.any() {
        let fe_new = sandwich(&a, [de[0].exp(), de[1].exp(), de[2].exp()], &v);
        for c in 0..3 {
            for r in 0..3 {
                fe_out[c][r] = F4::select(plastic, fe_new[c][r], f[c][r]);
            }
        }
    }
    Updated {
        fe: fe_out,
        tau,
        basis: [b0, b1, b2],
        dissipation,
        plastic_strain,
        regular,
        plastic,
        apex: kinds.apex,
        compression: kinds.compression,
        extension: kinds.extension,
    }
}

#[cfg(test)]
mod tests {
    use super::super::Update;
    use super::super::tests::{differ, sand_psi as material};
    use super::*;

    /// Lane `l`'s update from trial `fe` and its renewed basis, if the kernel finished it.
    fn taken(s: &Solved, l: usize, fe: DMat3) -> Option<(Update, DMat3)> {
        let (mut fe, mut tau, mut basis) = (fe, DMat3::ZERO, DMat3::ZERO);
        let b = s.write(l, &mut fe, &mut tau, &mut basis)?;
        let u = Update {
            fe,
            tau,
            dissipation_jm3: b.dissipation_jm3,
            plastic_strain: b.plastic_strain,
            case: b.case,
        };
        Some((u, basis))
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
        loop {
            let size = 10f64.powf(rng.random_range(-4.0..-0.5));
            let g = DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-size..size)));
            let f = DMat3::IDENTITY + g;
            if f.determinant() > 0.0 {
                return f;
            }
        }
    }

    /// The kernel's lanes are the scalar update to round-off — every case, both surfaces,
    /// with and without cohesion and dilatancy, Mohr–Coulomb's plane, edges and apex — and
    /// hand back only the degenerate stretches.
    #[test]
    fn the_lanes_are_the_scalar_update() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut cases: HashMap<String, usize> = HashMap::new();
        for (surface, psi) in [
            (Surface::matched_drucker_prager(30.0, 0.0), 0.0),
            (Surface::matched_drucker_prager(35.0, 2e4), 10.0),
            (
                Surface::MohrCoulomb {
                    friction_angle_deg: 30.0,
                    cohesion_pa: 0.0,
                },
                0.0,
            ),
            (
                Surface::MohrCoulomb {
                    friction_angle_deg: 40.0,
                    cohesion_pa: 5e4,
                },
                20.0,
            ),
        ] {
            let m = material(surface, psi);
            let k = Kernel::of(&m).expect("constant moduli, DP or MC");
            for _ in 0..3000 {
                let fe: [DMat3; L] = std::array::from_fn(|_| trial(&mut rng));
                let start: [DMat3; L] = std::array::from_fn(|_| {
                    DMat3::from_quat(glam::DQuat::from_scaled_axis(DVec3::new(
                        rng.random_range(-0.1..0.1),
                        rng.random_range(-0.1..0.1),
                        rng.random_range(-0.1..0.1),
                    )))
                });
                let solved = update(Some(k), &fe, &start);
                let mut elastic = 0;
                for l in 0..L {
                    let mut b = start[l];
                    let (w, v) = solved.eigen(l);
                    // The eigen-solve is the scalar one's (the lanes' own test, in math).
                    let (w0, _) = crate::math::sym_eigen_from(fe[l].transpose() * fe[l], start[l]);
                    for i in 0..3 {
                        assert!((w[i] - w0[i]).abs() <= 1e-12 * w0[i].abs().max(1e-3));
                    }
                    let scalar = super::super::update_given(&m, fe[l], w, v, &mut b);
                    let Some((u, basis)) = taken(&solved, l, fe[l]) else {
                        let degenerate =
                            w.iter().any(|&w| w <= TINY_STRETCH2) || fe[l].determinant() <= 0.0;
                        assert!(degenerate, "handed back: {:?}", scalar.case);
                        *cases.entry("handed back".into()).or_default() += 1;
                        continue;
                    };
                    assert!(differ(basis, b) < 1e-14, "{basis} vs {b}");
                    assert_eq!(u.case, scalar.case, "F = {}", fe[l]);
                    let scale = scalar
                        .tau
                        .to_cols_array()
                        .iter()
                        .fold(1e3f64, |a, x| a.max(x.abs()));
                    assert!(
                        differ(u.tau, scalar.tau) <= 1e-9 * scale,
                        "{} vs {}",
                        u.tau,
                        scalar.tau
                    );
                    assert!(
                        differ(u.fe, scalar.fe) <= 1e-12,
                        "{} vs {}",
                        u.fe,
                        scalar.fe
                    );
                    let d = scalar.dissipation_jm3.abs().max(1e-3);
                    assert!((u.dissipation_jm3 - scalar.dissipation_jm3).abs() <= 1e-8 * d);
                    assert!((u.plastic_strain - scalar.plastic_strain).abs() <= 1e-12);
                    *cases.entry(format!("{:?}", u.case)).or_default() += 1;
                    elastic += usize::from(u.case == Case::Elastic);
                }
                if elastic == L {
                    // The kernel's short cut (no exponentials).
                    *cases.entry("all four elastic".into()).or_default() += 1;
                }
            }
        }
        println!("{cases:?}");
        for c in [
            "all four elastic",
            "Elastic",
            "Plane",
            "EdgeCompression",
            "EdgeExtension",
            "Apex",
            "handed back",
        ] {
            assert!(cases.get(c).copied().unwrap_or(0) > 100, "{c}: {cases:?}");
        }
    }

    /// The AVX2 build gives the plain build's bits, eigen-solves included.
    #[test]
    fn the_avx2_lanes_are_the_plain_ones() {
        if !crate::math::has_avx2() {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for surface in [
            Surface::matched_drucker_prager(30.0, 1e3),
            Surface::MohrCoulomb {
                friction_angle_deg: 30.0,
                cohesion_pa: 0.0,
            },
        ] {
            let m = material(surface, 5.0);
            let k = Kernel::of(&m).unwrap();
            for _ in 0..2000 {
                let fe: [DMat3; L] = std::array::from_fn(|_| trial(&mut rng));
                let start: [DMat3; L] = std::array::from_fn(|l| {
                    DMat3::from_quat(glam::DQuat::from_scaled_axis(DVec3::splat(0.2 * l as f64)))
                });
                let vector = update(Some(k), &fe, &start);
                let plain = solve(Some(k), &fe, &start);
                for (l, &fe) in fe.iter().enumerate() {
                    let (e1, e2) = (vector.eigen(l), plain.eigen(l));
                    assert_eq!(e1.0.map(f64::to_bits), e2.0.map(f64::to_bits));
                    assert_eq!(
                        e1.1.to_cols_array().map(f64::to_bits),
                        e2.1.to_cols_array().map(f64::to_bits)
                    );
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
                    let (a, b) = (taken(&vector, l, fe), taken(&plain, l, fe));
                    assert_eq!(bits(a), bits(b));
                }
            }
        }
    }

    /// Materials the kernel does not cover run the scalar update.
    #[test]
    fn curves_and_nonlinear_surfaces_have_no_kernel() {
        let m = Material::new(
            1600.0,
            Elastic::Constant {
                bulk_pa: 2e7,
                shear_pa: 1e7,
            },
            Surface::NonlinearMc {
                a: 1.0,
                tension_pa: 1e3,
                exponent: 0.8,
            },
            0.0,
        );
        assert!(Kernel::of(&m).is_none());
    }
}
