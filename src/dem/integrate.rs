//! Integration of the grains' motion (the module doc of [`super::world`] has the equations):
//! the half kicks, the drift with the exact free rotation, each body's [`Motion`] for the force
//! loop, and the end-of-step pass that takes the kinetic stress and finds a grain that blew up.
//! Each runs over the bodies in parallel for many bodies, in chunks that do not depend on the
//! thread count wherever a sum is taken.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::body::{Body, BodyShape, GrainKind, renormalized, rotate_free, rotation_by};

#[derive(Debug, Clone, Copy)]
pub(super) struct Inverse {
    /// 1/kg.
    pub mass: f64,
    /// Inverse principal moments, 1/(kg m2).
    pub inertia: DVec3,
}

/// A body's position and the absolute velocity field of its material, packed for the force
/// loop (one cache line per random access).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Motion {
    /// Centroid, m.
    pub x: DVec3,
    /// Absolute velocity of the centroid v' + L x, m/s.
    pub v: DVec3,
    /// Angular velocity, rad/s.
    pub w: DVec3,
    /// The body's grain kind.
    pub kind: u32,
}

/// How far a body's surface may have moved since the pair list was built (the Verlet test):
/// its fluctuation displacement (the affine part is bounded by the cell strain) plus what
/// its rotation can move a surface point, m.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Moved {
    pub displacement_m: DVec3,
    pub turned_m: f64,
}

/// Below this many bodies a fork–join of the pool costs more than the work it shares (1000
/// spheres ran slower on 2 threads than on 1 when every loop forked).
pub(super) const PARALLEL_BODIES: usize = 4_096;
/// The same for the drift when some grains are not isotropic: their free rotation
/// ([`super::body::rotate_free`], five sub-rotations) makes a body's drift about eight times a
/// sphere's (perf, 1,000 hexapods).
pub(super) const PARALLEL_TURNING: usize = 512;
/// Bodies per chunk of the kinetic stress sum: one chunk below [`PARALLEL_BODIES`] (the
/// plain sum in body order), else fixed chunks, summed in parallel when there are threads,
/// in an order that does not depend on their number.
pub(super) fn kinetic_chunk(n: usize) -> usize {
    if n < PARALLEL_BODIES { n.max(1) } else { 1024 }
}

/// Whether a loop over `n` items is worth the pool.
pub(super) fn parallel(n: usize, threshold: usize) -> bool {
    n >= threshold && rayon::current_num_threads() > 1
}

/// Bodies at once: parallel chunks when the pool has more than one thread. Returns the sum
/// of what `f` returns (in a thread-count-dependent order when parallel).
pub(super) fn for_each_body(
    bodies: &mut [Body],
    f: impl Fn(usize, &mut Body) -> f64 + Sync,
) -> f64 {
    if !parallel(bodies.len(), PARALLEL_BODIES) {
        bodies.iter_mut().enumerate().map(|(i, b)| f(i, b)).sum()
    } else {
        bodies
            .par_iter_mut()
            .enumerate()
            .with_min_len(1024)
            .map(|(i, b)| f(i, b))
            .sum()
    }
}

/// Like [`for_each_body`], each body with its own slots of `a` and `b`, in parallel from
/// `threshold` bodies (in tasks of at least a quarter of it): [`PARALLEL_BODIES`], or
/// [`PARALLEL_TURNING`] for the drift of grains that turn by the splitting.
pub(super) fn for_each_body_with<A: Send, B: Send>(
    bodies: &mut [Body],
    a: &mut [A],
    b: &mut [B],
    threshold: usize,
    f: impl Fn(usize, &mut Body, &mut A, &mut B) + Sync,
) {
    if !parallel(bodies.len(), threshold) {
        for (i, ((body, a), b)) in bodies.iter_mut().zip(a).zip(b).enumerate() {
            f(i, body, a, b);
        }
    } else {
        bodies
            .par_iter_mut()
            .zip(a.par_iter_mut())
            .zip(b.par_iter_mut())
            .enumerate()
            .with_min_len((threshold / 4).max(1))
            .for_each(|(i, ((body, a), b))| f(i, body, a, b));
    }
}

/// The end of a step over the bodies, in chunks of [`kinetic_chunk`] (in parallel for many
/// bodies): `kick` each body (given its index), then add it to the kinetic sum Σ m v' ⊗ v'
/// (summed as [`World::kinetic_sum`] sums it) and find the first that blew up ([`blow_up`]).
pub(super) fn end_of_step(
    bodies: &mut [Body],
    kinds: &[GrainKind],
    limit2: f64,
    kick: impl Fn(usize, &mut Body) + Sync,
) -> (DMat3, Option<usize>) {
    let chunk = |at: usize, bodies: &mut [Body]| {
        let (mut kin, mut blown) = (KineticSum::default(), None);
        for (idx, b) in (at..).zip(bodies) {
            kick(idx, b);
            kin.add(b, &kinds[b.kind as usize]);
            if blown.is_none() && may_have_blown(b, limit2) && blow_up(b, limit2).is_some() {
                blown = Some(idx);
            }
        }
        (kin.matrix(), blown)
    };
    let size = kinetic_chunk(bodies.len());
    let parts: Vec<(DMat3, Option<usize>)> = if !parallel(bodies.len(), PARALLEL_BODIES) {
        let chunks = bodies.chunks_mut(size).enumerate();
        chunks.map(|(c, ch)| chunk(c * size, ch)).collect()
    } else {
        let chunks = bodies.par_chunks_mut(size).enumerate();
        chunks.map(|(c, ch)| chunk(c * size, ch)).collect()
    };
    parts
        .into_iter()
        .fold((DMat3::ZERO, None), |(kin, blown), (k, b)| {
            (kin + k, blown.or(b))
        })
}

/// Half kick of one body without local damping: v' += (F/m − L v') dt/2, L_w += τ dt/2.
#[inline(always)]
pub(super) fn kick_body(
    b: &mut Body,
    f: DVec3,
    tq: DVec3,
    inv_mass: f64,
    l: LinearMap,
    dt_half: f64,
) {
    b.velocity_ms += (f * inv_mass - l.apply(b.velocity_ms)) * dt_half;
    b.angular_momentum += tq * dt_half;
}

/// A sum of m v' ⊗ v' over bodies, kept as its six distinct entries: the same bits as the
/// full matrices' sum (v_a v_b m and v_b v_a m are the same number), in two thirds of the
/// arithmetic.
#[derive(Clone, Copy, Default)]
pub(super) struct KineticSum([f64; 6]);

impl KineticSum {
    /// Add one body's m v' ⊗ v'.
    #[inline(always)]
    pub(super) fn add(&mut self, b: &Body, k: &GrainKind) {
        let (v, m) = (b.velocity_ms, k.mass_kg);
        let terms = [
            v.x * v.x,
            v.x * v.y,
            v.x * v.z,
            v.y * v.y,
            v.y * v.z,
            v.z * v.z,
        ];
        for (s, t) in self.0.iter_mut().zip(terms) {
            *s += t * m;
        }
    }

    pub(super) fn matrix(self) -> DMat3 {
        let [xx, xy, xz, yy, yz, zz] = self.0;
        DMat3::from_cols_array(&[xx, xy, xz, xy, yy, yz, xz, yz, zz])
    }
}

/// Whether [`blow_up`] may find something wrong with a body: true whenever it does (a
/// non-finite velocity makes |v|² NaN or infinite, and a sum is finite only if every term
/// is), in a third of its instructions.
#[inline(always)]
pub(super) fn may_have_blown(b: &Body, limit2: f64) -> bool {
    let (x, v2) = (b.position_m, b.velocity_ms.length_squared());
    v2 > limit2 || v2.is_nan() || !(x.x + x.y + x.z).is_finite()
}

/// What is wrong with a body that blew up: a non-finite state, or a speed whose square is
/// over `limit2`; `None` if nothing.
#[inline(always)]
pub(super) fn blow_up(b: &Body, limit2: f64) -> Option<String> {
    if !b.position_m.is_finite() || !b.velocity_ms.is_finite() {
        Some("a non-finite position or velocity".to_string())
    } else if b.velocity_ms.length_squared() > limit2 {
        Some(format!("a speed of {:e} m/s", b.velocity_ms.length()))
    } else {
        None
    }
}

/// The drift of one step: x ← (I + L dt) x + (I + L dt/2) v' dt, the free rotation, the
/// Verlet displacement, and the body's [`Motion`] for the force loop.
pub(super) struct Drift {
    pub affine: LinearMap,
    pub convect: LinearMap,
    pub l: LinearMap,
    pub dt: f64,
}

impl Drift {
    #[inline(always)]
    pub(super) fn body(
        &self,
        b: &mut Body,
        k: &GrainKind,
        inverse: &Inverse,
        moved: &mut Moved,
        m: &mut Motion,
    ) {
        let dt = self.dt;
        // The fluctuation is carried by the mid-step deformation: with the affine part this
        // makes x(t + dt) second-order accurate (free grains move straight).
        let fluctuation = self.convect.apply(b.velocity_ms) * dt;
        b.position_m = self.affine.apply(b.position_m) + fluctuation;
        let w = if k.isotropic {
            // Isotropic inertia: ω is constant in a free flight, one exact rotation.
            let w = b.angular_momentum * inverse.inertia.x;
            b.orientation = renormalized(rotation_by(w * dt) * b.orientation);
            w
        } else {
            turn_free(b, k, dt)
        };
        moved.displacement_m += fluctuation;
        if !matches!(k.shape, BodyShape::Sphere { .. }) {
            // A sphere's surface does not move when it turns.
            moved.turned_m += w.length() * dt * k.bounding_radius_m;
        }
        // What the force loop reads, while the body is at hand.
        *m = motion_of(b, k, inverse, self.l);
    }
}

/// The free rotation of a body of anisotropic inertia over `dt`; returns its angular
/// velocity at the start, rad/s. Out of line, so the spheres' per-body loop does not carry
/// it.
#[inline(never)]
pub(super) fn turn_free(b: &mut Body, k: &GrainKind, dt: f64) -> DVec3 {
    let w = b.angular_velocity(k.inertia_kgm2);
    b.orientation = rotate_free(b.orientation, b.angular_momentum, k.inertia_kgm2, dt);
    w
}

/// A matrix of the integrator (L, I + L dt, I + L dt/2) applied to vectors, with a path for a
/// diagonal one: the triaxial, oedometric and isotropic loadings, and rest. Where the matrix is
/// diagonal both paths give the same values (the skipped terms are products with exact zeros;
/// at most the sign of a zero result differs), in three multiplications instead of fifteen
/// operations; the step applies five such products per body.
#[derive(Debug, Clone, Copy)]
pub(super) struct LinearMap {
    m: DMat3,
    diagonal: Option<DVec3>,
}

impl LinearMap {
    pub(super) fn new(m: DMat3) -> Self {
        let off = [
            m.x_axis.y, m.x_axis.z, m.y_axis.x, m.y_axis.z, m.z_axis.x, m.z_axis.y,
        ];
        let diagonal = off
            .iter()
            .all(|&v| v == 0.0)
            .then(|| DVec3::new(m.x_axis.x, m.y_axis.y, m.z_axis.z));
        Self { m, diagonal }
    }

    #[inline(always)]
    pub(super) fn apply(&self, v: DVec3) -> DVec3 {
        match self.diagonal {
            Some(d) => d * v,
            None => self.m * v,
        }
    }
}

/// A body's [`Motion`] in the velocity gradient `l`.
#[inline(always)]
pub(super) fn motion_of(b: &Body, k: &GrainKind, inverse: &Inverse, l: LinearMap) -> Motion {
    let w = if k.isotropic {
        b.angular_momentum * inverse.inertia.x
    } else {
        b.angular_velocity(k.inertia_kgm2)
    };
    Motion {
        x: b.position_m,
        v: b.velocity_ms + l.apply(b.position_m),
        w,
        kind: b.kind,
    }
}

pub(super) trait SignumOrZero {
    fn signum_or_zero(self) -> Self;
}

impl SignumOrZero for DVec3 {
    fn signum_or_zero(self) -> Self {
        let s = |v: f64| {
            if v > 0.0 {
                1.0
            } else if v < 0.0 {
                -1.0
            } else {
                0.0
            }
        };
        DVec3::new(s(self.x), s(self.y), s(self.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The diagonal path of [`LinearMap`] gives the full product's values, and a matrix with
    /// any off-diagonal entry takes the full product.
    #[test]
    fn linear_map_diagonal_path_is_the_full_product() {
        let vs = [
            DVec3::new(1.5e-3, -2.25e-4, 7.0),
            DVec3::new(-0.3, 0.0, 1e-300),
            DVec3::new(3.0e8, -1.0e-12, 0.125),
        ];
        let diag = DMat3::from_diagonal(DVec3::new(1.0 + 1e-9, 1.0, 1.0 - 3e-7));
        let mut sheared = DMat3::from_diagonal(DVec3::new(0.0, 0.0, -0.5));
        sheared.y_axis.x = 1e-3;
        for m in [diag, DMat3::ZERO, DMat3::IDENTITY, sheared] {
            let map = LinearMap::new(m);
            assert_eq!(map.diagonal.is_some(), m != sheared);
            for v in vs {
                assert_eq!(map.apply(v), m * v, "{m} {v}");
            }
        }
    }
}
