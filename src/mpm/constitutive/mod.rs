//! The MPM's material law (docs/DESIGN.md, "The MPM"): Hencky elasticity from the material card's
//! B and μ_L curves, plasticity by return mapping in principal Hencky strain onto the card's
//! yield surface.
//!
//! Per particle and step: the trial elastic deformation `F_E = (I + Δt C) F_E` is split by
//! SVD, `F_E = U Σ Vᵀ`; the principal Hencky strains `ε = ln Σ` give (in
//! [`hencky::Elastic`]) the principal Kirchhoff stresses; [`return_map`] brings a trial state
//! outside the surface back onto it; the returned strains rebuild `F_E = U exp(ε) Vᵀ` and
//! the Kirchhoff stress `τ = U diag(τ_i) Uᵀ` the next particle-to-grid transfer uses.
//! The solver's path takes Σ² and V from the eigen-decomposition of `F_Eᵀ F_E` and never
//! forms U: with `A = F_E V = U Σ` both products are written in A (see `update_given`).
//! For Drucker–Prager, Mohr–Coulomb and F (at b = 1, which is Mohr–Coulomb; at ½ < b < 1
//! without dilatancy, its envelope tabulated), with constant moduli or a card's curves, the
//! whole update runs eight particles side by side
//! (`mpm::fast::constitutive`), its middle in f32 on the strains relative to the identity, to
//! f32's digits the same (Drucker–Prager at constant moduli and sand's strains without the
//! eigen-solve: the left Hencky strain by the logarithm's series in `F_E F_Eᵀ − I`); other
//! materials (F with dilatancy, or at b = ½) take the scalar update after eigen-solves four
//! side by side.
//! The yield surface is applied to the Kirchhoff stress (τ = J σ; the elastic J of sand
//! stays within 1e-3 of 1 at scene pressures, so the Cauchy surface of the card is met to
//! that accuracy).

mod drucker_prager;
pub mod hencky;
mod material;
pub(crate) mod mohr_coulomb;
mod nonlinear_f;
pub(crate) mod principal;
pub mod return_map;

use glam::{DMat3, DVec3, Mat3};

use crate::math::sym_eigen_from;
use crate::mpm::fast::constitutive as lanes;
use crate::mpm::fast::eigen::{EIGEN_LANES, sym_eigen_lanes};

pub use hencky::Elastic;
pub use lanes::Step;
pub use material::Material;
pub use principal::{Booked, Case};
pub use return_map::{Returned, return_map};

/// The result of one particle's constitutive update.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Update {
    /// The returned elastic deformation gradient.
    pub fe: DMat3,
    /// Kirchhoff stress (tension positive), Pa.
    pub tau: DMat3,
    /// Plastic dissipation of the step per unit reference volume, J/m3.
    pub dissipation_jm3: f64,
    /// Norm of the plastic Hencky strain increment.
    pub plastic_strain: f64,
    pub case: Case,
}

impl Update {
    /// What the update books besides the state.
    pub fn booked(&self) -> Booked {
        Booked {
            dissipation_jm3: self.dissipation_jm3,
            plastic_strain: self.plastic_strain,
            case: self.case,
        }
    }
}

/// SVD of a 3x3 matrix with positive determinant: `f = U diag(σ) Vᵀ`, U and V rotations.
pub fn svd(f: DMat3) -> (DMat3, DVec3, DMat3) {
    let (w, v) = sym_eigen_from(f.transpose() * f, DMat3::IDENTITY);
    svd_given(f, w, v)
}

/// The SVD of `f` from the eigen-decomposition `(w, v)` of `fᵀf`.
fn svd_given(f: DMat3, w: [f64; 3], v: DMat3) -> (DMat3, DVec3, DMat3) {
    let sigma = DVec3::new(
        w[0].max(0.0).sqrt(),
        w[1].max(0.0).sqrt(),
        w[2].max(0.0).sqrt(),
    );
    // U = F V Σ⁻¹, column by column; orthonormalised for the (rare) tiny singular values.
    let fv = f * v;
    let mut u0 = fv.x_axis / sigma.x.max(1e-30);
    let mut u1 = fv.y_axis / sigma.y.max(1e-30);
    u0 = u0.normalize_or(DVec3::X);
    u1 = (u1 - u0 * u0.dot(u1)).normalize_or(u0.any_orthonormal_vector());
    let mut u2 = u0.cross(u1);
    let mut s = sigma;
    if fv.z_axis.dot(u2) < 0.0 {
        // det F < 0 cannot happen for a physical F; keep U a rotation, flip σ3.
        s.z = -s.z;
    }
    if !u2.is_finite() {
        u2 = DVec3::Z;
    }
    (DMat3::from_cols(u0, u1, u2), s, v)
}

/// One particle's update from its trial elastic deformation gradient.
pub fn update(m: &Material, fe_trial: DMat3) -> Update {
    let mut basis = DMat3::IDENTITY;
    update_from(m, fe_trial, &mut basis)
}

/// [`update`] with the SVD started from the particle's last right singular vectors `basis`,
/// which it then updates (re-orthonormalised, so round-off does not build up over steps).
pub fn update_from(m: &Material, fe_trial: DMat3, basis: &mut DMat3) -> Update {
    let (w, v) = sym_eigen_from(fe_trial.transpose() * fe_trial, *basis);
    update_given(m, fe_trial, w, v, basis)
}

/// The eigen-solves of the solver's path stop at off-diagonals of this relative size, not at
/// round-off. Dropping off-diagonals of size δ (relative to σ² ≈ 1) moves the principal
/// strains by at most δ/2 and turns the principal axes only where two stretches lie within
/// about δ of each other, where the turn changes τ by at most about 2μ δ and F_E by about δ:
/// at δ = 1e-12, under 1e-4 Pa for μ = 1e7 Pa. Warm-started from the last step's axes, one
/// Jacobi sweep mostly reaches it; round-off took a second (1.64 sweeps a call on the bench
/// column; the constitutive pass then took 15% longer).
pub const EIGEN_TOLERANCE_MPM: f64 = 1e-12;

/// The trial F_E of a step: `(I + Δt C) F_E`, C the particle's affine velocity field (in
/// f32, as the particles keep it: `Particles::c`; taken as f64, exactly).
#[inline(always)]
pub fn trial(c: Mat3, dt: f64, fe: DMat3) -> DMat3 {
    (DMat3::IDENTITY + c.as_dmat3() * dt) * fe
}

/// Particles a call of [`update_lanes`] takes.
pub const UPDATE_LANES: usize = lanes::KERNEL_LANES;

/// [`update_from`] for [`UPDATE_LANES`] particles at once, in place, after their step: `fe`
/// holds F_E before it, is stepped to the trial `(I + Δt C) F_E` ([`trial`], C and Δt from `step`, in
/// the kernel where its f64 lanes read F_E; before, G2P wrote the trial F_E and this pass
/// read it back) and gets the returned F_E, `tau` gets the stress (in f32, as the particles
/// keep it: `Particles::tau`), `basis` the renewed start basis (left as it was where the
/// lane kernel's Drucker–Prager series ran, which needs none).
/// For the materials the lane kernel covers (module `lanes`: Drucker–Prager, Mohr–Coulomb
/// or F (b = 1, or ½ < b < 1 without dilatancy), constant moduli or curves) the eight go through it side by side, and the lanes it
/// hands back take the scalar update; for other materials (and on x86-64 without AVX2) the
/// eigen-solves of `F_Eᵀ F_E` go four side by side ([`crate::mpm::fast::eigen::sym_eigen_f4`]) and the
/// rest is the scalar update.
///
/// In place because the lanes' results go straight from the lanes to the particle state:
/// through an [`Update`] on the stack, a matrix was stored one entry at a time and loaded
/// back two at a time, which the processor cannot forward from the stores (perf: 4–5% of a
/// step on the copy of the basis alone; and so for the booked numbers, until
/// `lanes::Solved::write` was inlined here).
#[inline]
pub fn update_lanes(
    m: &Material,
    step: Step<'_>,
    fe: &mut [DMat3; UPDATE_LANES],
    tau: &mut [Mat3; UPDATE_LANES],
    basis: &mut [DMat3; UPDATE_LANES],
) -> [Booked; UPDATE_LANES] {
    match updated(m, step, (fe, tau, basis)) {
        Updated::Kernel(solved) => {
            std::array::from_fn(|l| solved.booked(l).expect("a lane finished"))
        }
        Updated::Lanes(booked) => booked,
    }
}

/// [`update_lanes`] booking only what the solver sums: each lane's plastic strain added to
/// `plastic`, and the lanes' dissipations (J/m3) times `vol` added to `dissipated` in lane
/// order (the sums [`update_lanes`]'s bookings give, the same bits). When the kernel
/// finishes all eight lanes, the sums come straight from its lanes: through eight
/// [`Booked`] on the stack, each tested for a handed-back lane, the booking took about 4%
/// of a step (perf, 64³ bench, 1 thread).
#[inline]
pub fn update_lanes_summed(
    m: &Material,
    step: Step<'_>,
    state: LaneState<'_>,
    plastic: &mut [f64; UPDATE_LANES],
    vol: f64,
    dissipated: &mut f64,
) {
    summed(updated(m, step, state), plastic, vol, dissipated);
}

/// Particles a call of [`update_lanes_summed16`] takes.
pub const UPDATE_LANES_WIDE: usize = 2 * UPDATE_LANES;

/// [`update_lanes_summed`] of two groups of eight in order (the same results, sums and
/// bits), through the kernel's sixteen-lane build where the processor runs it
/// (`lanes::update16`: half the instructions of two eight-lane calls in one 512-bit register
/// each, docs/perf.md), else by halves.
#[inline]
pub fn update_lanes_summed16(
    m: &Material,
    step: Step<'_, UPDATE_LANES_WIDE>,
    (fe, tau, basis): (
        &mut [DMat3; UPDATE_LANES_WIDE],
        &mut [Mat3; UPDATE_LANES_WIDE],
        &mut [DMat3; UPDATE_LANES_WIDE],
    ),
    plastic: &mut [f64; UPDATE_LANES_WIDE],
    vol: f64,
    dissipated: &mut f64,
) {
    let mut solved = [lanes::Solved::default(), lanes::Solved::default()];
    let done =
        (m.kernel.as_ref()).is_some_and(|k| lanes::update16(k, step, fe, tau, basis, &mut solved));
    let (fe, tau) = (fe.as_chunks_mut().0, tau.as_chunks_mut().0);
    let (basis, plastic) = (basis.as_chunks_mut().0, plastic.as_chunks_mut().0);
    let c = step.c.as_chunks().0;
    for h in 0..2 {
        let state = (&mut fe[h], &mut tau[h], &mut basis[h]);
        if done {
            summed(
                finished(m, &solved[h], state),
                &mut plastic[h],
                vol,
                dissipated,
            );
        } else {
            let step = Step {
                c: &c[h],
                dt: step.dt,
            };
            update_lanes_summed(m, step, state, &mut plastic[h], vol, dissipated);
        }
    }
}

/// [`update_lanes_summed`]'s sums of `u`.
#[inline(always)]
fn summed(u: Updated, plastic: &mut [f64; UPDATE_LANES], vol: f64, dissipated: &mut f64) {
    match u {
        Updated::Kernel(solved) => {
            let (d, e) = solved.sums();
            for l in 0..UPDATE_LANES {
                plastic[l] += e[l];
                *dissipated += d[l] * vol;
            }
        }
        Updated::Lanes(booked) => {
            for (p, b) in plastic.iter_mut().zip(booked) {
                *p += b.plastic_strain;
                *dissipated += b.dissipation_jm3 * vol;
            }
        }
    }
}

/// F_E, τ and the basis of [`UPDATE_LANES`] particles, updated in place.
pub type LaneState<'a> = (
    &'a mut [DMat3; UPDATE_LANES],
    &'a mut [Mat3; UPDATE_LANES],
    &'a mut [DMat3; UPDATE_LANES],
);

/// How [`updated`] booked eight lanes.
enum Updated {
    /// The lane kernel finished all eight: its bookings.
    Kernel(lanes::Solved),
    /// Each lane's booking: the lanes the kernel handed back taken by the scalar update,
    /// and where the kernel does not apply (or run here: AVX2 on x86-64), the eigen-solves
    /// four side by side and the rest scalar.
    Lanes([Booked; UPDATE_LANES]),
}

/// The update of [`update_lanes`], in place.
#[inline(always)]
fn updated(m: &Material, step: Step<'_>, (fe, tau, basis): LaneState<'_>) -> Updated {
    let mut solved = lanes::Solved::default();
    // The kernel by reference: by value, its 168 bytes were a `memcpy` call a group.
    let done =
        (m.kernel.as_ref()).is_some_and(|k| lanes::update(k, step, fe, tau, basis, &mut solved));
    if done {
        return finished(m, &solved, (fe, tau, basis));
    }
    let mut booked = [Booked::default(); UPDATE_LANES];
    for (fe, c) in fe.iter_mut().zip(step.c) {
        *fe = trial(*c, step.dt, *fe);
    }
    for (l, u) in eigen_side_by_side(m, fe, basis).iter().enumerate() {
        (fe[l], tau[l]) = (u.fe, u.tau.as_mat3());
        booked[l] = u.booked();
    }
    Updated::Lanes(booked)
}

/// The bookings of eight lanes the kernel ran on (`solved`), the lanes it handed back taken
/// by the scalar update.
#[inline(always)]
fn finished(m: &Material, solved: &lanes::Solved, (fe, tau, basis): LaneState<'_>) -> Updated {
    if solved.all_regular() {
        return Updated::Kernel(*solved);
    }
    Updated::Lanes(std::array::from_fn(|l| match solved.booked(l) {
        Some(b) => b,
        None => {
            let u = update_from(m, fe[l], &mut basis[l]);
            (fe[l], tau[l]) = (u.fe, u.tau.as_mat3());
            u.booked()
        }
    }))
}

/// The updates of [`UPDATE_LANES`] particles from their trial `fe` without the lane kernel:
/// the eigen-solves of `F_Eᵀ F_E` four side by side ([`sym_eigen_lanes`], started from and
/// renewing `basis`), the rest scalar ([`update_given`]); τ in f64, before the particles'
/// f32 ([`super::Particles::tau`]).
#[inline(always)]
fn eigen_side_by_side(
    m: &Material,
    fe: &[DMat3; UPDATE_LANES],
    basis: &mut [DMat3; UPDATE_LANES],
) -> [Update; UPDATE_LANES] {
    let mut out = [Update::default(); UPDATE_LANES];
    for h in 0..UPDATE_LANES / EIGEN_LANES {
        let at = h * EIGEN_LANES..(h + 1) * EIGEN_LANES;
        let ftf: [DMat3; EIGEN_LANES] =
            std::array::from_fn(|l| fe[at.start + l].transpose() * fe[at.start + l]);
        let start: [DMat3; EIGEN_LANES] = std::array::from_fn(|l| basis[at.start + l]);
        let eigen = sym_eigen_lanes(&ftf, &start, EIGEN_TOLERANCE_MPM);
        for (l, (w, v)) in at.zip(eigen) {
            out[l] = update_given(m, fe[l], w, v, &mut basis[l]);
        }
    }
    out
}

/// Below this squared singular value (or with det F_E ≤ 0) the update takes the explicit
/// SVD ([`svd_given`]), whose U stays a rotation however degenerate F_E is.
pub(super) const TINY_STRETCH2: f64 = 1e-8;

/// The update from the eigen-decomposition `(w, v)` of `F_Eᵀ F_E`.
///
/// U is not formed: with `A = F_E V = U Σ`, the stress `τ = U diag(τ_i) Uᵀ` is
/// `A diag(τ_i / σ_i²) Aᵀ` and the returned `F_E = U diag(e^{ε_i}) Vᵀ` is
/// `A diag(e^{ε_i} / σ_i) Vᵀ`, and `ε_i = ½ ln σ_i²` needs no square root. This skips the
/// normalisations and Gram–Schmidt of U (and their chain of square roots and divisions),
/// exact for the stretches of sand (σ ≈ 1); degenerate F_E go through [`svd_given`].
pub(super) fn update_given(
    m: &Material,
    fe_trial: DMat3,
    w: [f64; 3],
    v: DMat3,
    basis: &mut DMat3,
) -> Update {
    let b0 = v.x_axis.normalize();
    let b1 = (v.y_axis - b0 * b0.dot(v.y_axis)).normalize();
    *basis = DMat3::from_cols(b0, b1, b0.cross(b1));
    // Written to send NaN to the explicit path too.
    let regular = w.iter().all(|&x| x > TINY_STRETCH2) && fe_trial.determinant() > 0.0;
    if !regular {
        return update_degenerate(m, fe_trial, svd_given(fe_trial, w, v));
    }
    let a = fe_trial * v;
    finish(
        fe_trial,
        return_map(m, w.map(|x| 0.5 * x.ln())),
        |e| scale_columns(a, std::array::from_fn(|k| e[k].exp() / w[k].sqrt())) * v.transpose(),
        |s| scale_columns(a, std::array::from_fn(|k| s[k] / w[k])) * a.transpose(),
    )
}

/// The update of a returned state `r`: F_E is `rebuilt` from the returned principal strains,
/// except that an elastic step keeps the trial F_E as it is (cheaper, and no round-off added
/// to F_E step after step); τ is `stress` of the principal stresses.
fn finish(
    fe_trial: DMat3,
    r: Returned,
    rebuilt: impl FnOnce([f64; 3]) -> DMat3,
    stress: impl FnOnce([f64; 3]) -> DMat3,
) -> Update {
    Update {
        fe: if r.case == Case::Elastic {
            fe_trial
        } else {
            rebuilt(r.strain)
        },
        tau: stress(r.stress_pa),
        dissipation_jm3: r.dissipation_jm3,
        plastic_strain: r.plastic_strain,
        case: r.case,
    }
}

/// `m diag(d)`.
fn scale_columns(m: DMat3, d: [f64; 3]) -> DMat3 {
    DMat3::from_cols(m.x_axis * d[0], m.y_axis * d[1], m.z_axis * d[2])
}

/// The update through an explicit SVD `F_E = U Σ Vᵀ`, for the degenerate stretches
/// [`update_given`] hands over.
fn update_degenerate(
    m: &Material,
    fe_trial: DMat3,
    (u, sigma, v): (DMat3, DVec3, DMat3),
) -> Update {
    let eps = DVec3::new(
        sigma.x.max(1e-12).ln(),
        sigma.y.max(1e-12).ln(),
        sigma.z.max(1e-12).ln(),
    );
    finish(
        fe_trial,
        return_map(m, [eps.x, eps.y, eps.z]),
        |e| u * DMat3::from_diagonal(DVec3::from_array(e.map(f64::exp))) * v.transpose(),
        |s| u * DMat3::from_diagonal(DVec3::from_array(s)) * u.transpose(),
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::material::Surface;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Sand with constant moduli (the lane tests share it).
    pub(crate) fn sand_psi(surface: Surface, psi_deg: f64) -> Material {
        Material::new(
            1600.0,
            Elastic::Constant {
                bulk_pa: 2e7,
                shear_pa: 1e7,
            },
            surface,
            psi_deg,
        )
    }

    fn sand(surface: Surface) -> Material {
        sand_psi(surface, 0.0)
    }

    /// The largest entry of `a − b` in magnitude (the lane tests share it).
    pub(crate) fn differ(a: DMat3, b: DMat3) -> f64 {
        (a - b)
            .to_cols_array()
            .iter()
            .fold(0.0, |m, x| m.max(x.abs()))
    }

    fn close(a: DMat3, b: DMat3, scale: f64) -> bool {
        differ(a, b) <= 1e-9 * scale
    }

    /// The update without U (stress and F_E from A = F_E V) is the update through the
    /// explicit SVD, elastic and plastic, over stretches far beyond sand's.
    #[test]
    fn the_update_without_u_is_the_update_through_the_svd() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut cases = std::collections::HashMap::new();
        for surface in [
            Surface::MohrCoulomb {
                friction_angle_deg: 30.0,
                cohesion_pa: 1e3,
            },
            Surface::matched_drucker_prager(30.0, 0.0),
        ] {
            let m = sand(surface);
            for _ in 0..2000 {
                let size = rng.random_range(1e-4..0.3);
                let g =
                    DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-size..size)));
                let f = DMat3::IDENTITY + g;
                if f.determinant() <= 0.0 {
                    continue;
                }
                let (w, v) = crate::math::sym_eigen_from(f.transpose() * f, DMat3::IDENTITY);
                let mut basis = DMat3::IDENTITY;
                let direct = update_given(&m, f, w, v, &mut basis);
                let svd = update_degenerate(&m, f, svd_given(f, w, v));
                assert_eq!(direct.case, svd.case, "F = {f}");
                let scale = svd
                    .tau
                    .to_cols_array()
                    .iter()
                    .fold(1e3f64, |a, x| a.max(x.abs()));
                assert!(
                    close(direct.tau, svd.tau, scale),
                    "{} vs {}",
                    direct.tau,
                    svd.tau
                );
                assert!(close(direct.fe, svd.fe, 1.0), "{} vs {}", direct.fe, svd.fe);
                *cases.entry(format!("{:?}", svd.case)).or_insert(0) += 1;
            }
        }
        // Both branches were exercised.
        assert!(cases.get("Elastic").copied().unwrap_or(0) > 50, "{cases:?}");
        assert!(cases.len() >= 3, "{cases:?}");
    }

    /// Near-isotropic stretches (where the axes are least determined), turned, cold and warm
    /// started: `n` rounds of [`UPDATE_LANES`] trial F_E and start bases.
    fn near_isotropic(n: usize) -> Vec<([DMat3; UPDATE_LANES], [DMat3; UPDATE_LANES])> {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        (0..n)
            .map(|round| {
                let mut fe = [DMat3::IDENTITY; UPDATE_LANES];
                let mut start = [DMat3::IDENTITY; UPDATE_LANES];
                for l in 0..UPDATE_LANES {
                    let q = glam::DQuat::from_scaled_axis(DVec3::new(
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-3.0..3.0),
                    ));
                    // Stretches from 1e-3 apart down to 1e-9 apart (nearly isotropic).
                    let spread = 10f64.powf(rng.random_range(-9.0..-3.0));
                    let d = DVec3::new(1.0 + rng.random_range(-1e-3..1e-3), 0.0, 0.0);
                    let d = DVec3::new(
                        d.x,
                        d.x + spread * rng.random_range(-1.0..1.0),
                        d.x - spread,
                    );
                    let r = DMat3::from_quat(q);
                    fe[l] = DMat3::from_quat(glam::DQuat::from_scaled_axis(DVec3::splat(0.3)))
                        * r
                        * DMat3::from_diagonal(d)
                        * r.transpose();
                    if round % 2 == 1 {
                        // Warm: last step's axes, a small turn away.
                        let near = glam::DQuat::from_scaled_axis(DVec3::new(1e-4, -2e-4, 5e-5));
                        start[l] = DMat3::from_quat(near * q);
                    }
                }
                (fe, start)
            })
            .collect()
    }

    /// The largest changes of τ and F_E, and whether every case agrees, of
    /// [`update_lanes`] against [`update_from`] (the round-off eigen-solve, f64) on `rounds`.
    fn lanes_against_scalar(
        m: &Material,
        rounds: &[([DMat3; UPDATE_LANES], [DMat3; UPDATE_LANES])],
    ) -> (f64, f64, bool) {
        let (mut worst_tau, mut worst_fe, mut cases) = (0.0f64, 0.0f64, true);
        for (fe, start) in rounds {
            let mut basis = *start;
            // τ as the update gives it: the kernel's in f32 (as the particles keep it), the
            // other materials' in f64, before the particles' rounding to f32 (6e-8 of τ,
            // above the loose tolerance's bound).
            let lanes: [(DMat3, DMat3, Case); UPDATE_LANES] = if m.kernel.is_some() {
                let (mut lane_fe, mut lane_tau) = (*fe, [Mat3::ZERO; UPDATE_LANES]);
                let booked = update_lanes(m, Step::NONE, &mut lane_fe, &mut lane_tau, &mut basis);
                std::array::from_fn(|l| (lane_fe[l], lane_tau[l].as_dmat3(), booked[l].case))
            } else {
                eigen_side_by_side(m, fe, &mut basis).map(|u| (u.fe, u.tau, u.case))
            };
            for (l, (lane_fe, lane_tau, case)) in lanes.into_iter().enumerate() {
                let mut b = start[l];
                let tight = update_from(m, fe[l], &mut b);
                cases &= tight.case == case;
                worst_tau = worst_tau.max(differ(tight.tau, lane_tau));
                worst_fe = worst_fe.max(differ(tight.fe, lane_fe));
            }
        }
        (worst_tau, worst_fe, cases)
    }

    /// [`lanes_against_scalar`] on 250 rounds of [`near_isotropic`] stretches: every case
    /// the same, τ within `tau_mu` times μ (1e7 Pa, `sand`'s) and F_E within `fe`.
    fn near_isotropic_within(m: &Material, tau_mu: f64, fe: f64) {
        let mu = 1e7;
        let (worst_tau, worst_fe, cases) = lanes_against_scalar(m, &near_isotropic(250));
        println!("worst |dtau| {worst_tau:e} Pa, |dF_E| {worst_fe:e}");
        assert!(cases);
        assert!(worst_tau < tau_mu * mu, "tau moved by {worst_tau} Pa");
        assert!(worst_fe < fe, "F_E moved by {worst_fe}");
    }

    /// The loose eigen tolerance of the materials without a lane kernel moves τ by under
    /// 1e-10 μ and F_E by under 1e-10 against the round-off solve, on near-isotropic
    /// stretches.
    #[test]
    fn the_loose_eigen_tolerance_moves_the_update_by_under_its_bound() {
        // F with dilatancy: the lane kernel takes F only without.
        let m = sand_psi(
            Surface::NonlinearMc {
                a: 0.6,
                tension_pa: 1e3,
                exponent: 0.8,
            },
            10.0,
        );
        assert!(m.kernel.is_none());
        near_isotropic_within(&m, 1e-10, 1e-10);
    }

    /// The lane kernel on the same near-isotropic stretches: within its f32 digits of the
    /// scalar update (these strains are under about 1e-3, where the stress is under about
    /// 4e-3 μ): τ within 1e-6 μ and F_E within 3e-9, 3e-6 of the strain (as in the kernel's
    /// own test, `lanes::tests`).
    #[test]
    fn near_isotropic_stretches_in_the_lane_kernel() {
        let m = sand(Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: 1e3,
        });
        assert!(m.kernel.is_some());
        near_isotropic_within(&m, 1e-6, 3e-9);
    }

    /// [`update_lanes`] takes the step `(I + Δt C) F_E` as G2P took it before: the same bits
    /// as [`trial`] first and no step after, with and without the kernel (near-isotropic
    /// stretches, some handed back by the kernel as degenerate).
    #[test]
    fn the_lanes_take_the_step_as_the_scalar_trial() {
        let kernel = sand(Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: 0.0,
        });
        let no_kernel = sand_psi(
            Surface::NonlinearMc {
                a: 0.6,
                tension_pa: 1e3,
                exponent: 0.8,
            },
            10.0,
        );
        assert!(no_kernel.kernel.is_none());
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let bits = |m: &[DMat3; UPDATE_LANES]| m.map(|m| m.to_cols_array().map(f64::to_bits));
        for m in [&kernel, &no_kernel] {
            for (round, (mut fe, start)) in near_isotropic(60).into_iter().enumerate() {
                if round % 5 == 0 {
                    fe[3] = DMat3::from_diagonal(DVec3::new(1.0, 1.0, 1e-6));
                }
                let c: [Mat3; UPDATE_LANES] = std::array::from_fn(|_| {
                    Mat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-30.0..30.0)))
                });
                let dt = 3e-4;
                let (mut f1, mut t1, mut b1) = (fe, [Mat3::ZERO; UPDATE_LANES], start);
                let one = update_lanes(m, Step { c: &c, dt }, &mut f1, &mut t1, &mut b1);
                let mut f2 = fe.map(|f| f);
                for (f, c) in f2.iter_mut().zip(&c) {
                    *f = trial(*c, dt, *f);
                }
                let (mut t2, mut b2) = ([Mat3::ZERO; UPDATE_LANES], start);
                let two = update_lanes(m, Step::NONE, &mut f2, &mut t2, &mut b2);
                assert_eq!(bits(&f1), bits(&f2));
                let bits_f32 =
                    |m: &[Mat3; UPDATE_LANES]| m.map(|m| m.to_cols_array().map(f32::to_bits));
                assert_eq!(bits_f32(&t1), bits_f32(&t2));
                assert_eq!(bits(&b1), bits(&b2));
                assert_eq!(one, two);
            }
        }
    }

    /// A degenerate F_E (a flat particle, or an inverted one) takes the explicit SVD and
    /// gives a finite state.
    #[test]
    fn degenerate_stretches_stay_finite() {
        let m = sand(Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: 0.0,
        });
        for f in [
            DMat3::from_diagonal(DVec3::new(1.0, 1.0, 1e-6)),
            DMat3::from_diagonal(DVec3::new(1.0, 1.0, -0.9)),
        ] {
            let u = update(&m, f);
            assert!(u.tau.is_finite() && u.fe.is_finite(), "{f}: {u:?}");
        }
    }
}
