//! The MPM continuum solver (docs/DESIGN.md stage 4, "The MPM"): explicit 3D MLS-MPM with APIC
//! transfers (Hu et al. 2018) on a uniform grid with quadratic B-splines.
//!
//! One [`Solver::step`]:
//!
//! | stage | file | does |
//! |---|---|---|
//! | time step | [`timestep`] | Δt = CFL dx / (c + max particle speed), c = sqrt((B + 4/3 μ)/ρ) |
//! | particle to grid | [`fast::p2g`] | mass and APIC momentum with the MLS stress force, parallel by coloured blocks |
//! | grid update | [`grid_update`] | velocities, gravity, colliders with friction, domain walls |
//! | grid to particle | [`fast::g2p`] | velocity, affine C, positions, F_E ← (I + Δt C) F_E, return mapping ([`constitutive`]) |
//!
//! The same step written as the equations read, scalar and f64, is [`mod@reference`]: the executable
//! spec of the fast path ([`fast`]: sorting, blocks, colours, owners, prefetch, the vector
//! builds), tested against it.
//!
//! Every [`REORDER_EVERY`] steps the particles are put in memory in the order P2G visits
//! them (by block, and by cell within the block), so that P2G reads their state in runs and
//! G2P's grid reads follow the grid; a particle's `id` follows it ([`Particles::id`]).
//!
//! The stages are rayon loops, each thread over the particles, blocks and tiles it owns in
//! every pass (`owner_bounds`): step the solver from a worker of the pool that runs them
//! (`ThreadPool::install`, as the CLI does). From any other thread each loop hands its work
//! to the pool and sleeps until it is done; at 1 thread on the 64³ bench that cost a
//! quarter of the step.
//!
//! The transfers' products and sums are fused multiply-adds where they can be (one rounding
//! instead of two; the AVX2 builds need FMA, `crate::math::has_avx2_fma`): P2G's scatter
//! takes three instructions a node, G2P's gather eight a row of three nodes.
//!
//! Units SI. The state is f64 but for the stress τ, which the constitutive kernel takes in
//! f32 and the particles keep so ([`Particles::tau`]), and the affine field C, which G2P
//! takes afresh from the grid each step ([`Particles::c`]). The kernel works in f32 in its
//! middle, on strains relative to the identity (the eigen-solve, the return, τ), and adds
//! its results to the f64 state so that no f32 round-off builds up in it
//! (`fast::constitutive`).

pub mod collider;
pub mod constitutive;
pub mod fast;
pub mod grid_update;
pub mod reference;
pub mod size;
pub mod timestep;

use std::time::Instant;

use glam::{DMat3, DVec3, Mat3};

pub use collider::{Collider, Motion, Shape};
pub use constitutive::Material;

/// Steps between two reorderings of the particles in memory by block (`fast::p2g::Scratch::reorder`).
/// A particle moves under a cell a step (the CFL number), so between two reorderings the
/// order stays close to P2G's.
pub const REORDER_EVERY: u64 = 16;

/// Why a simulation stops.
#[derive(Debug, thiserror::Error)]
pub enum MpmError {
    #[error(
        "the MPM blew up at step {step} (t = {time_s:e} s): particle {particle} has {what}; \
         hint: lower the CFL number (now {cfl}) or check the material's moduli"
    )]
    BlowUp {
        step: u64,
        time_s: f64,
        particle: usize,
        what: String,
        cfl: f64,
    },
    #[error("{0}")]
    Invalid(String),
}

/// The grid and the solver's numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Lower corner of the grid, m.
    pub origin_m: DVec3,
    /// Cell size, m.
    pub dx_m: f64,
    /// Cells along each axis.
    pub cells: [usize; 3],
    pub gravity_ms2: DVec3,
    /// Δt = cfl dx / (c + v_max).
    pub cfl: f64,
    /// Friction of the domain's own walls (the grid's boundary layer).
    pub wall_friction: f64,
    /// Grid velocity damping rate ζ (1/s): `v ← v (1 − ζ Δt)`. 0 in scenes; used to bring a
    /// body to rest before a measurement (an explicit, booked-out preparation step).
    pub damping_per_s: f64,
}

impl Params {
    /// Nodes along each axis (cells + 1).
    pub fn nodes(&self) -> [usize; 3] {
        self.cells.map(|c| c + 1)
    }

    /// A grid of `n`³ cells of size `dx` from the origin, no gravity, no damping, frictionless
    /// walls (the transfers' unit tests).
    #[cfg(test)]
    pub(crate) fn cube(n: usize, dx: f64) -> Self {
        Self {
            origin_m: DVec3::ZERO,
            dx_m: dx,
            cells: [n; 3],
            gravity_ms2: DVec3::ZERO,
            cfl: 0.5,
            wall_friction: 0.0,
            damping_per_s: 0.0,
        }
    }
}

/// Particle state (structure of arrays).
#[derive(Debug, Clone, Default)]
pub struct Particles {
    pub x: Vec<DVec3>,
    pub v: Vec<DVec3>,
    /// APIC affine velocity C, 1/s, in f32: G2P takes it afresh from the grid each step,
    /// so nothing builds up in it, and its round-off (6e-8 of C) is far below the
    /// transfers' own error; the constitutive pass reads it (exactly, as f64) for the trial
    /// `(I + Δt C) F_E` and P2G for the affine momentum. Half the bytes of f64: it is written
    /// and read twice a step.
    pub c: Vec<Mat3>,
    /// Elastic deformation gradient F_E.
    pub fe: Vec<DMat3>,
    /// Kirchhoff stress (tension positive) after the last return mapping, Pa, in f32: the
    /// lane kernel takes τ in f32 (`fast::constitutive`), so it is stored exactly, and τ
    /// is taken afresh from F_E each step, so nothing builds up in it (the scalar update's
    /// f64 τ is rounded to it, 6e-8 of the stress). Half the bytes of f64 each step: the
    /// constitutive pass writes it and P2G reads it.
    pub tau: Vec<Mat3>,
    /// Cumulated plastic Hencky strain.
    pub plastic: Vec<f64>,
    /// Right singular vectors of F_E at the last update that took the eigen-solve: where
    /// the next one starts (Drucker–Prager at sand's strains needs none and leaves it).
    pub basis: Vec<DMat3>,
    /// Each particle's index at creation: the solver keeps the particles in memory in
    /// block order ([`REORDER_EVERY`]), so the index of a particle changes over a run and
    /// `id` is what follows it (the frames are written in creation order).
    pub id: Vec<u32>,
    /// Reference volume and mass of one particle, m3 and kg.
    pub volume_m3: f64,
    pub mass_kg: f64,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Particles at rest, unstressed, at `positions`.
    pub fn at_rest(positions: Vec<DVec3>, volume_m3: f64, density_kgm3: f64) -> Self {
        let n = positions.len();
        Self {
            x: positions,
            v: vec![DVec3::ZERO; n],
            c: vec![Mat3::ZERO; n],
            fe: vec![DMat3::IDENTITY; n],
            tau: vec![Mat3::ZERO; n],
            plastic: vec![0.0; n],
            basis: vec![DMat3::IDENTITY; n],
            id: (0..n as u32).collect(),
            volume_m3,
            mass_kg: volume_m3 * density_kgm3,
        }
    }
    /// `v` (one value a particle, in the particles' present order) in creation order: the
    /// value of the particle of id k at k.
    pub fn by_id<T: Copy + Default>(&self, v: &[T]) -> Vec<T> {
        assert_eq!(v.len(), self.id.len(), "one value a particle");
        let mut out = vec![T::default(); v.len()];
        for (&id, &x) in self.id.iter().zip(v) {
            out[id as usize] = x;
        }
        out
    }
    /// Pressure of particle i (compression positive), Pa.
    pub fn pressure(&self, i: usize) -> f64 {
        let t = self.tau[i].as_dmat3();
        -(t.x_axis.x + t.y_axis.y + t.z_axis.z) / 3.0 / self.fe[i].determinant()
    }
}

/// Wall-clock time per stage and counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Timers {
    /// P2G, the sort and the reordering of the particles in memory included.
    pub p2g_s: f64,
    pub grid_s: f64,
    pub g2p_s: f64,
    /// The part of g2p spent in SVD and return mapping (its own pass over the particles).
    pub constitutive_s: f64,
}

impl Timers {
    /// Adds `other`'s times to these (a run's repetitions summed).
    pub fn add(&mut self, other: &Timers) {
        self.p2g_s += other.p2g_s;
        self.grid_s += other.grid_s;
        self.g2p_s += other.g2p_s;
        self.constitutive_s += other.constitutive_s;
    }
}

/// One grid node: momentum (velocity after the grid update) in lanes 0–2 and mass in lane 3,
/// side by side and 32-byte aligned, so a transfer moves a node as one 4-wide vector
/// (one AVX2 register, two SSE2 ones): P2G adds `w (m_p v + affine d, m_p)` in one go.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
pub struct Node(pub [f64; 4]);

impl Node {
    pub fn mass(&self) -> f64 {
        self.0[3]
    }
    /// Momentum after P2G, velocity after the grid update.
    pub fn momentum(&self) -> DVec3 {
        DVec3::new(self.0[0], self.0[1], self.0[2])
    }
    #[inline(always)]
    pub(crate) fn new(v: DVec3, w: f64) -> Self {
        Self([v.x, v.y, v.z, w])
    }
    #[inline(always)]
    fn scale(self, s: f64) -> Self {
        let a = self.0;
        Self([a[0] * s, a[1] * s, a[2] * s, a[3] * s])
    }
    /// `self s + acc`, lane by lane, fused (one rounding, as the FMA instruction).
    #[inline(always)]
    fn fma(self, s: f64, acc: Self) -> Self {
        let (a, c) = (self.0, acc.0);
        Self(std::array::from_fn(|l| a[l].mul_add(s, c[l])))
    }
}

/// The grid's nodes, x fastest, then y, then z.
#[derive(Debug, Clone, Default)]
pub struct Grid {
    pub nodes: Vec<Node>,
}

/// The solver.
pub struct Solver {
    pub params: Params,
    pub material: Material,
    pub colliders: Vec<Collider>,
    /// Read by [`Solver::particles`], changed through [`Solver::particles_mut`] (which
    /// forgets `speed2`).
    particles: Particles,
    /// The largest |v|² of the particles as the last G2P left them (found there, run by
    /// run, where the velocities are at hand): the next step's time step needs no pass of
    /// its own over them. `None` before the first step
    /// and once the particles were lent out to be changed.
    speed2: Option<f64>,
    pub grid: Grid,
    pub time_s: f64,
    pub step: u64,
    pub dt: f64,
    /// Plastic dissipation so far, J.
    pub dissipated_j: f64,
    pub timers: Timers,
    /// Steps between reorderings of the particles in memory ([`REORDER_EVERY`]; 0: never,
    /// and the particles keep their indices).
    pub reorder_every: u64,
    scratch: fast::p2g::Scratch,
}

impl Solver {
    pub fn new(
        params: Params,
        material: Material,
        colliders: Vec<Collider>,
        particles: Particles,
    ) -> Result<Self, MpmError> {
        if !(params.dx_m > 0.0 && params.cfl > 0.0 && params.cfl <= 1.0) {
            return Err(MpmError::Invalid(format!(
                "dx must be positive and the CFL number in (0, 1], got {} and {}",
                params.dx_m, params.cfl
            )));
        }
        if params.cells.iter().any(|c| *c < 8) {
            return Err(MpmError::Invalid(format!(
                "the grid needs at least 8 cells per axis, got {:?}",
                params.cells
            )));
        }
        let count = particles.len();
        let mut seen = vec![false; count];
        let ids_ok = particles.id.len() == count
            && (particles.id.iter()).all(|&i| {
                seen.get_mut(i as usize)
                    .is_some_and(|s| !std::mem::replace(s, true))
            });
        if !ids_ok {
            return Err(MpmError::Invalid(format!(
                "the particles' ids must be 0..{count} in some order, one each"
            )));
        }
        let n: usize = params.nodes().iter().product();
        let s = Self {
            params,
            material,
            colliders,
            particles,
            speed2: None,
            grid: Grid {
                nodes: vec![Node::default(); n],
            },
            time_s: 0.0,
            step: 0,
            dt: 0.0,
            dissipated_j: 0.0,
            timers: Timers::default(),
            reorder_every: REORDER_EVERY,
            scratch: fast::p2g::Scratch::default(),
        };
        s.check_inside()?;
        Ok(s)
    }

    /// The particles.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// The particles, to be changed between steps (the next step finds their fastest
    /// afresh, and P2G sorts any moved out of their blocks anew).
    pub fn particles_mut(&mut self) -> &mut Particles {
        self.speed2 = None;
        &mut self.particles
    }

    /// Every particle must sit where its 3x3x3 stencil is on the grid, away from the
    /// boundary layer.
    fn check_inside(&self) -> Result<(), MpmError> {
        let p = &self.params;
        match self.particles.x.iter().position(|x| outside(p, *x)) {
            Some(i) => Err(self.left_the_grid(i)),
            None => Ok(()),
        }
    }

    /// The error of particle `i` found [`outside`].
    fn left_the_grid(&self, i: usize) -> MpmError {
        let id = self.particles.id[i] as usize;
        left_the_grid(
            &self.params,
            self.step,
            self.time_s,
            id,
            self.particles.x[i],
        )
    }

    /// One step (module doc).
    pub fn step(&mut self) -> Result<(), MpmError> {
        let speed2 = self.speed2.take();
        self.dt = timestep::time_step(self, speed2);
        let t0 = Instant::now();
        fast::p2g::particle_to_grid(self);
        let t1 = Instant::now();
        grid_update::update(self);
        let t2 = Instant::now();
        let done = fast::g2p::grid_to_particle(self);
        self.timers.p2g_s += (t1 - t0).as_secs_f64();
        self.timers.grid_s += (t2 - t1).as_secs_f64();
        self.timers.g2p_s += t2.elapsed().as_secs_f64();
        self.timers.constitutive_s += done.constitutive_s;
        self.dissipated_j += done.dissipated_j;
        self.speed2 = Some(done.speed2);
        self.time_s += self.dt;
        self.step += 1;
        if let Some(i) = done.outside {
            return Err(self.left_the_grid(i));
        }
        if self.reorder_every > 0 && self.step.is_multiple_of(self.reorder_every) {
            let t = Instant::now();
            let keys = fast::p2g::Keys::new(&self.params);
            self.scratch.reorder(&mut self.particles, &keys);
            self.timers.p2g_s += t.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// Kinetic energy of the particles, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.particles.mass_kg
            * self
                .particles
                .v
                .iter()
                .map(|v| v.length_squared())
                .sum::<f64>()
    }

    /// Total momentum, kg m/s.
    pub fn momentum(&self) -> DVec3 {
        self.particles.v.iter().copied().sum::<DVec3>() * self.particles.mass_kg
    }

    /// Node index of grid coordinates.
    pub fn node(&self, i: usize, j: usize, k: usize) -> usize {
        let n = self.params.nodes();
        i + n[0] * (j + n[1] * k)
    }
}

/// The error of particle `particle` (its id), found at `x` [`outside`] the grid of `p` at
/// step `step` and time `time_s`.
pub(crate) fn left_the_grid(
    p: &Params,
    step: u64,
    time_s: f64,
    particle: usize,
    x: DVec3,
) -> MpmError {
    MpmError::BlowUp {
        step,
        time_s,
        particle,
        what: if x.is_finite() {
            format!("left the grid (at {x:?} m)")
        } else {
            "a non-finite position".into()
        },
        cfl: p.cfl,
    }
}

/// Whether a particle at `x` is off the grid (or not finite): its 3x3x3 stencil must lie on
/// the grid, away from the boundary layer.
#[inline(always)]
pub(crate) fn outside(p: &Params, x: DVec3) -> bool {
    let r = (x - p.origin_m) / p.dx_m;
    // Spelled out (a NaN or infinite coordinate fails its comparisons): as `any` over the
    // axes, it was a call in G2P's loop.
    let within = |r: f64, cells: usize| 2.0 <= r && r <= cells as f64 - 2.0;
    !(within(r.x, p.cells[0]) && within(r.y, p.cells[1]) && within(r.z, p.cells[2]))
}

/// Quadratic B-spline weights and their base node along one axis for grid coordinate `r`
/// (position / dx): `base = floor(r − ½)`, `f = r − base`.
#[inline]
pub fn weights(r: f64) -> (i64, [f64; 3], f64) {
    let base = floor(r - 0.5);
    let f = r - base;
    (
        base as i64,
        [
            0.5 * (1.5 - f).powi(2),
            0.75 - (f - 1.0).powi(2),
            0.5 * (f - 0.5).powi(2),
        ],
        f,
    )
}

/// A particle's 3×3×3 stencil: its base node, and per axis the [`weights`] and the
/// particle's offset `f` from the base node (in cells).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stencil {
    pub base: [usize; 3],
    pub w: [[f64; 3]; 3],
    pub f: [f64; 3],
}

impl Stencil {
    /// The stencil of position `x` on the grid at `origin` with cell size 1/`inv_dx`. The
    /// particle must be inside the grid (`Solver::check_inside`), so the base is not negative.
    #[inline(always)]
    pub fn at(x: DVec3, origin: DVec3, inv_dx: f64) -> Self {
        let r = (x - origin) * inv_dx;
        let (bx, wx, fx) = weights(r.x);
        let (by, wy, fy) = weights(r.y);
        let (bz, wz, fz) = weights(r.z);
        Self {
            base: [bx as usize, by as usize, bz as usize],
            w: [wx, wy, wz],
            f: [fx, fy, fz],
        }
    }

    /// [`Stencil::at`] with the three axes side by side in one AVX2 register: the same
    /// operations lane by lane (`floor` exact, `powi(2)` one product), so the same stencil for
    /// every finite position whose base fits an `i32`, without the scalar floors' saturating
    /// conversions.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn at_avx2(x: DVec3, origin: DVec3, inv_dx: f64) -> Self {
        use std::arch::x86_64::*;
        let (r, base) = base_avx2(x, origin, inv_dx);
        let f = _mm256_sub_pd(r, base);
        let lanes = |v: __m256d| {
            let mut a = [0.0; 4];
            // SAFETY: `a` holds four f64 (an unaligned store).
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
            a
        };
        let [w0, w1, w2] = weights_avx2(f).map(lanes);
        let b = _mm256_cvttpd_epi32(base);
        let index = |i: i32| i as i64 as usize;
        let f = lanes(f);
        Self {
            base: [
                index(_mm_extract_epi32::<0>(b)),
                index(_mm_extract_epi32::<1>(b)),
                index(_mm_extract_epi32::<2>(b)),
            ],
            w: [
                [w0[0], w1[0], w2[0]],
                [w0[1], w1[1], w2[1]],
                [w0[2], w1[2], w2[2]],
            ],
            f: [f[0], f[1], f[2]],
        }
    }

    /// Whether every node of the stencil is one of a grid's `nodes` (negative bases, which
    /// wrap, and those of non-finite positions are not).
    #[inline(always)]
    pub fn on(&self, nodes: [usize; 3]) -> bool {
        let fits = |k: usize| self.base[k] < nodes[k].saturating_sub(2);
        fits(0) && fits(1) && fits(2)
    }

    /// The index of the first node of stencil row (j, k) on a grid `nx` × `ny` nodes across.
    #[inline(always)]
    pub fn row(&self, j: usize, k: usize, nx: usize, ny: usize) -> usize {
        nx * ((self.base[1] + j) + ny * (self.base[2] + k)) + self.base[0]
    }
}

/// The grid coordinates `r = (x − origin) / dx` of position `x` (lanes x, y, z, 0) and its
/// stencil's base node `floor(r − ½)` as a float, in AVX2 registers: the first steps of
/// [`weights`], exact, for [`Stencil::at_avx2`] and the block keys (`fast::p2g::Keys::key_avx2`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn base_avx2(
    x: DVec3,
    origin: DVec3,
    inv_dx: f64,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let quad = |v: DVec3| _mm256_set_pd(0.0, v.z, v.y, v.x);
    coords_avx2(quad(x), quad(origin), _mm256_set1_pd(inv_dx))
}

/// [`base_avx2`] lane by lane, for lanes that are any coordinates `x` with their `origin`:
/// `r = (x − origin) / dx` and `floor(r − ½)`. Also the four-lane transfers' and block keys',
/// whose lanes are four particles along one axis.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn coords_avx2(
    x: std::arch::x86_64::__m256d,
    origin: std::arch::x86_64::__m256d,
    inv_dx: std::arch::x86_64::__m256d,
) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let r = _mm256_mul_pd(_mm256_sub_pd(x, origin), inv_dx);
    (r, _mm256_floor_pd(_mm256_sub_pd(r, _mm256_set1_pd(0.5))))
}

/// The quadratic B-spline weights of [`weights`] lane by lane from the offsets `f` from the
/// base node: `½(1.5 − f)²`, `0.75 − (f − 1)²`, `½(f − 0.5)²` (each square one product).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn weights_avx2(f: std::arch::x86_64::__m256d) -> [std::arch::x86_64::__m256d; 3] {
    use std::arch::x86_64::*;
    let c = _mm256_set1_pd;
    let sq = |a: __m256d| _mm256_mul_pd(a, a);
    [
        _mm256_mul_pd(c(0.5), sq(_mm256_sub_pd(c(1.5), f))),
        _mm256_sub_pd(c(0.75), sq(_mm256_sub_pd(f, c(1.0)))),
        _mm256_mul_pd(c(0.5), sq(_mm256_sub_pd(f, c(0.5)))),
    ]
}

/// The stencil base the four lanes of `base` (grid coordinates along one axis, as
/// [`coords_avx2`] gives them) share, if they share one and every node of its stencil is on
/// a grid of `nodes` along that axis (as [`Stencil::on`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn shared_base_avx2(base: std::arch::x86_64::__m256d, nodes: usize) -> Option<usize> {
    use std::arch::x86_64::*;
    let first = _mm256_permute4x64_pd::<0>(base);
    let same = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(base, first)) == 0b1111;
    let b0 = _mm256_cvtsd_f64(base);
    (same && b0 >= 0.0 && b0 < nodes.saturating_sub(2) as f64).then_some(b0 as usize)
}

/// `x.floor()` for |x| < 2⁶³ without the call into libm the baseline x86-64 build makes
/// (it has no rounding instruction before SSE4.1): truncate, then step down for negatives.
/// Exact: the same value as `f64::floor` in that range, without a call.
#[inline(always)]
pub fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x { t - 1.0 } else { t }
}

/// Each pool thread's share of the particles, the same in every pass of a step: thread t
/// (`rayon::broadcast`'s index) owns the particles from `bounds[t]` to `bounds[t + 1]`,
/// whole runs of [`OWNER_RUN`] (the particles lie in memory by block, so that is a slab of the
/// body) and, in P2G and the grid update, the blocks and tiles whose particles those are.
/// A particle's state and its nodes stay in one core's caches from pass to pass: with the
/// work handed out as it came (rayon's stealing), about half of what a pass read had last
/// been written by the other core (what that cost: docs/perf.md, "MPM").
pub(crate) fn owner_bounds(n: usize, threads: usize) -> Vec<usize> {
    let runs = n.div_ceil(OWNER_RUN);
    (0..=threads)
        .map(|t| (runs * t / threads * OWNER_RUN).min(n))
        .collect()
}

/// The runs of particles the owners' shares are made of ([`owner_bounds`]): G2P's runs,
/// whose dissipation sums are added in order.
pub(crate) const OWNER_RUN: usize = 256;

/// `v` cut at `bounds` into one part a thread, each taken once by its owner
/// ([`owner_bounds`]) inside a `rayon::broadcast`.
pub(crate) struct Owned<'a, T>(Vec<std::sync::Mutex<Option<&'a mut [T]>>>);

impl<'a, T> Owned<'a, T> {
    pub fn split(mut v: &'a mut [T], bounds: &[usize]) -> Self {
        let mut parts = Vec::with_capacity(bounds.len().saturating_sub(1));
        for w in bounds.windows(2) {
            let (part, rest) = v.split_at_mut(w[1] - w[0]);
            parts.push(std::sync::Mutex::new(Some(part)));
            v = rest;
        }
        Self(parts)
    }
    /// Thread `t`'s part (once).
    pub fn take(&self, t: usize) -> &'a mut [T] {
        let mut part = self.0[t].lock().expect("a part's lock is not poisoned");
        part.take().expect("each part is taken once, by its thread")
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn floor_is_f64_floor() {
        for x in [
            -3.0,
            -2.5,
            -1.0,
            -0.75,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            0.25,
            0.5,
            1.0,
            1.999_999_9,
            63.5,
            1e15 + 0.5,
            -1e15 - 0.5,
        ] {
            assert_eq!(super::floor(x), x.floor(), "{x}");
        }
        let mut x = -40.0;
        while x < 40.0 {
            assert_eq!(super::floor(x), x.floor(), "{x}");
            x += 0.013_7;
        }
    }

    /// The owners' shares cover the particles once, in order, in whole runs (the last
    /// thread takes the last, short run), as evenly as whole runs allow; with more threads
    /// than runs some own none.
    #[test]
    fn the_owners_shares_cover_the_particles_in_whole_runs() {
        let run = super::OWNER_RUN;
        for (n, threads) in [(0, 2), (1, 2), (1000, 2), (153_816, 2)]
            .into_iter()
            .chain([(153_816, 7), (5000, 3), (300, 4)])
        {
            let b = super::owner_bounds(n, threads);
            assert_eq!(b.len(), threads + 1);
            assert_eq!((b[0], b[threads]), (0, n), "{n} {threads}: {b:?}");
            let runs = n.div_ceil(run);
            for w in b.windows(2) {
                assert!(w[0] <= w[1], "{b:?}");
                assert!(w[0] % run == 0, "{b:?}");
                let owned = (w[1] - w[0]).div_ceil(run);
                assert!(owned <= runs.div_ceil(threads), "{n} {threads}: {b:?}");
                assert!(owned + 1 >= runs / threads, "{n} {threads}: {b:?}");
            }
        }
    }
}
