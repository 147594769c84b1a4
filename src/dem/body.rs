//! Bodies: the state of each grain and the per-shape data shared by grains of one kind.
//!
//! A [`GrainKind`] is built from a `grain::Grain`: its contact geometry is moved to the
//! body frame (origin at the centroid, axes along the principal axes of inertia), so the
//! inertia tensor is diagonal there. A [`Body`] holds position (the centroid, m), orientation
//! (body frame to world), the *fluctuating* translational velocity `v'` (the velocity minus the
//! affine field `L x`, m/s), the world angular velocity (rad/s) and the body-frame angular
//! momentum it comes from.

use glam::{DMat3, DQuat, DVec3};

use crate::grain::{Capsule, Grain, Shape};
use parry3d_f64::shape::ConvexPolyhedron;

/// Contact geometry in the body frame.
#[derive(Debug, Clone)]
pub enum BodyShape {
    Sphere {
        radius_m: f64,
    },
    Capsules(Vec<Capsule>),
    /// Convex pieces of a mesh grain (for contact) with the radius of curvature used by
    /// Hertz contacts between them (the equivalent-sphere radius of the grain).
    Convex(Vec<ConvexPolyhedron>),
}

/// Everything grains of one shape share.
#[derive(Debug, Clone)]
pub struct GrainKind {
    pub name: String,
    pub shape: BodyShape,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Principal moments of inertia (body frame), kg m2.
    pub inertia_kgm2: DVec3,
    /// Radius of the smallest sphere about the centroid that holds the grain, m.
    pub bounding_radius_m: f64,
    /// Equivalent-sphere radius (volume), m: the length scale of the grain.
    pub equivalent_radius_m: f64,
    /// Volume, m3.
    pub volume_m3: f64,
    /// Render mesh in the body frame (vertices, triangles).
    pub mesh: crate::grain::TriMesh,
    /// All principal moments equal (a sphere): rotation needs no splitting.
    pub isotropic: bool,
}

impl GrainKind {
    /// Whether grains of this kind can interlock: a union of several capsules or convex
    /// pieces (a single capsule, a sphere or one convex piece cannot hook a neighbour).
    pub fn interlocks(&self) -> bool {
        match &self.shape {
            BodyShape::Sphere { .. } => false,
            BodyShape::Capsules(c) => c.len() > 1,
            BodyShape::Convex(p) => p.len() > 1,
        }
    }

    /// The body-frame version of `grain` (module doc). Mesh grains are decomposed into convex
    /// pieces here (parry's VHACD).
    pub fn from_grain(grain: &Grain) -> Self {
        let (moments, axes) = grain.mass.principal();
        let isotropic = matches!(grain.shape, Shape::Sphere { .. });
        let c = grain.mass.centroid_m;
        let to_body = |p: DVec3| axes.transpose() * (p - c);
        let shape = match &grain.shape {
            Shape::Sphere { radius_m } => BodyShape::Sphere {
                radius_m: *radius_m,
            },
            Shape::Rods { capsules, .. } => BodyShape::Capsules(
                capsules
                    .capsules
                    .iter()
                    .map(|k| Capsule {
                        a_m: to_body(k.a_m),
                        b_m: to_body(k.b_m),
                        radius_m: k.radius_m,
                    })
                    .collect(),
            ),
            Shape::Mesh { mesh, .. } => {
                let pieces = crate::grain::decompose::convex_decomposition(
                    &mesh.map_vertices(to_body),
                    &Default::default(),
                );
                BodyShape::Convex(
                    pieces
                        .iter()
                        .filter_map(|p| ConvexPolyhedron::from_convex_hull(&p.vertices))
                        .collect(),
                )
            }
        };
        let mesh = grain.render_mesh().map_vertices(to_body);
        let bounding = mesh.vertices.iter().map(|v| v.length()).fold(0.0, f64::max);
        let bounding = match &shape {
            BodyShape::Sphere { radius_m } => *radius_m,
            BodyShape::Capsules(caps) => caps
                .iter()
                .map(|k| k.a_m.length().max(k.b_m.length()) + k.radius_m)
                .fold(0.0, f64::max),
            BodyShape::Convex(_) => bounding,
        };
        Self {
            name: grain.name(),
            shape,
            mass_kg: grain.mass.mass_kg(),
            inertia_kgm2: DVec3::from_array(moments),
            bounding_radius_m: bounding,
            equivalent_radius_m: grain.mass.equivalent_radius_m(),
            volume_m3: grain.mass.volume_m3,
            isotropic,
            mesh,
        }
    }

    /// World-frame axis-aligned half extents of the grain at orientation `q`, m.
    pub fn half_extents(&self, q: DQuat) -> DVec3 {
        match &self.shape {
            BodyShape::Sphere { radius_m } => DVec3::splat(*radius_m),
            BodyShape::Capsules(caps) => caps.iter().fold(DVec3::ZERO, |e, k| {
                let (a, b) = (q * k.a_m, q * k.b_m);
                e.max(a.abs().max(b.abs()) + DVec3::splat(k.radius_m))
            }),
            BodyShape::Convex(_) => DVec3::splat(self.bounding_radius_m),
        }
    }
}

/// The state of one grain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Index into the world's grain kinds.
    pub kind: u32,
    /// Centroid, m.
    pub position_m: DVec3,
    /// Rotation from the body frame to the world.
    pub orientation: DQuat,
    /// Fluctuating velocity v' = v - L x, m/s.
    pub velocity_ms: DVec3,
    /// Angular momentum in the world frame, kg m2/s.
    pub angular_momentum: DVec3,
}

impl Body {
    pub fn at_rest(kind: u32, position_m: DVec3, orientation: DQuat) -> Self {
        Self {
            kind,
            position_m,
            orientation,
            velocity_ms: DVec3::ZERO,
            angular_momentum: DVec3::ZERO,
        }
    }

    /// World angular velocity ω = R I⁻¹ Rᵀ L, rad/s.
    pub fn angular_velocity(&self, inertia: DVec3) -> DVec3 {
        let body = self.orientation.inverse() * self.angular_momentum;
        self.orientation * (body / inertia)
    }

    /// Set the angular velocity (world), rad/s.
    pub fn set_angular_velocity(&mut self, omega: DVec3, inertia: DVec3) {
        let body = self.orientation.inverse() * omega;
        self.angular_momentum = self.orientation * (body * inertia);
    }

    /// The world inertia tensor R I Rᵀ, kg m2.
    pub fn world_inertia(&self, inertia: DVec3) -> DMat3 {
        let r = DMat3::from_quat(self.orientation);
        r * DMat3::from_diagonal(inertia) * r.transpose()
    }
}

/// The rotation by the rotation vector `theta` (axis times angle, rad) as a unit quaternion.
/// Below 1e-3 rad (every step of a stable run) the half-angle cosine and sine are their Taylor
/// series to the sixth order, exact to round-off (the first term left out is below 1e-30):
/// no sine, cosine or square root per grain and step.
#[inline]
pub fn rotation_by(theta: DVec3) -> DQuat {
    let t2 = theta.length_squared();
    if t2 < 1e-6 {
        // cos(θ/2) and sin(θ/2)/θ.
        let c = 1.0 - t2 * (1.0 / 8.0 - t2 * (1.0 / 384.0 - t2 / 46_080.0));
        let s = 0.5 - t2 * (1.0 / 48.0 - t2 * (1.0 / 3_840.0 - t2 / 645_120.0));
        DQuat::from_xyzw(theta.x * s, theta.y * s, theta.z * s, c)
    } else {
        let angle = t2.sqrt();
        DQuat::from_axis_angle(theta / angle, angle)
    }
}

/// `q` scaled back to unit length when it is off by round-off only: one Newton step of
/// 1/sqrt(|q|²) from 1, exact to second order in the error (no square root, no division).
#[inline]
pub fn renormalized(q: DQuat) -> DQuat {
    q * (1.5 - 0.5 * q.length_squared())
}

/// Exact rotation of a free rigid body over `dt` by the symmetric splitting of Dullweber,
/// Leimkuhler and McLachlan (1997): rotations about the principal axes 1, 2 (half steps),
/// 3 (full step), 2, 1. Each sub-rotation is an exact flow of part of the kinetic energy, so
/// the world angular momentum is conserved exactly and the energy error stays bounded.
///
/// A sub-rotation by θ about body axis k is the quaternion r = cos(θ/2) + sin(θ/2) e_k: the
/// orientation becomes q r, and the body-frame angular momentum π turns by −θ about e_k (its
/// k component stays, the other two turn in their plane). Written out per axis, that is a
/// quarter of the general quaternion products; the orientation is brought back to unit length
/// once, at the end. [`rotate_free_plain`], the general products, is its twin (a test
/// compares them).
pub fn rotate_free(orientation: DQuat, angular_momentum: DVec3, inertia: DVec3, dt: f64) -> DQuat {
    let mut q = orientation.to_array(); // x, y, z, w
    let mut pi = (orientation.inverse() * angular_momentum).to_array();
    for (k, h) in SPLITTING {
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        let (c, s) = half_angle(pi[k] / inertia[k] * dt * h);
        // q r, r = (s e_k, c): its vector part is c q_v + s (w e_k + q_v × e_k).
        let [qk, qu, qv, w] = [q[k], q[u], q[v], q[3]];
        q[3] = c * w - s * qk;
        q[k] = c * qk + s * w;
        q[u] = c * qu + s * qv;
        q[v] = c * qv - s * qu;
        // π turned by −θ: cos θ = c² − s², sin θ = 2 s c.
        let (cos, sin) = (c * c - s * s, 2.0 * s * c);
        let (pu, pv) = (pi[u], pi[v]);
        pi[u] = cos * pu + sin * pv;
        pi[v] = cos * pv - sin * pu;
    }
    renormalized(DQuat::from_array(q))
}

/// The splitting's sub-rotations: (principal axis, fraction of the step).
const SPLITTING: [(usize, f64); 5] = [(0, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)];

/// cos(θ/2) and sin(θ/2), by the series of [`rotation_by`] below 1e-3 rad.
#[inline(always)]
fn half_angle(theta: f64) -> (f64, f64) {
    let t2 = theta * theta;
    if t2 < 1e-6 {
        let c = 1.0 - t2 * (1.0 / 8.0 - t2 * (1.0 / 384.0 - t2 / 46_080.0));
        let s = 0.5 - t2 * (1.0 / 48.0 - t2 * (1.0 / 3_840.0 - t2 / 645_120.0));
        (c, theta * s)
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        (c, s)
    }
}

/// [`rotate_free`] by general quaternion products, renormalized after each sub-rotation: the
/// plain twin its test compares it with.
pub fn rotate_free_plain(
    orientation: DQuat,
    angular_momentum: DVec3,
    inertia: DVec3,
    dt: f64,
) -> DQuat {
    let mut q = orientation;
    let mut pi = q.inverse() * angular_momentum; // body-frame angular momentum
    for (axis, h) in SPLITTING {
        let e = [DVec3::X, DVec3::Y, DVec3::Z][axis];
        let angle = pi[axis] / inertia[axis] * dt * h;
        let r = rotation_by(e * angle);
        q = renormalized(q * r);
        pi = r.inverse() * pi;
    }
    q
}

#[cfg(test)]
mod tests {
    use glam::{DQuat, DVec3};

    #[test]
    fn small_and_large_rotations_match_the_axis_angle_form() {
        let axis = DVec3::new(0.3, -0.8, 0.5).normalize();
        for angle in [0.0, 1e-9, 2e-5, 9.9e-4, 1.2e-3, 0.7, 3.0] {
            let q = super::rotation_by(axis * angle);
            let r = DQuat::from_axis_angle(axis, angle);
            assert!((q.length() - 1.0).abs() < 1e-15, "{angle}");
            let d = (q - r).length();
            // Round-off: a few units in the last place.
            assert!(d < 1e-15, "{angle}: {d:e}");
        }
        let off = DQuat::from_xyzw(0.1, 0.2, 0.3, 0.9).normalize() * (1.0 + 3e-12);
        assert!((super::renormalized(off).length() - 1.0).abs() < 1e-15);
    }

    /// The per-axis free rotation is the general products' to round-off, for small turns (the
    /// series) and large ones, over many steps.
    #[test]
    fn the_free_rotation_is_its_plain_twin() {
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut worst: f64 = 0.0;
        for case in 0..200 {
            let q0 = DQuat::from_xyzw(next(), next(), next(), next()).normalize();
            let l = DVec3::new(next(), next(), next());
            let inertia = DVec3::new(1.0 + next(), 1.2 + next(), 0.9 + next());
            // Turns of about 1e-4 rad a step (the series) and of about 0.5 rad.
            let dt = if case % 2 == 0 { 1e-4 } else { 0.5 };
            let (mut a, mut b) = (q0, q0);
            for _ in 0..100 {
                a = super::rotate_free(a, l, inertia, dt);
                b = super::rotate_free_plain(b, l, inertia, dt);
            }
            worst = worst.max((a - b).length().min((a + b).length()));
            assert!((a.length() - 1.0).abs() < 1e-14);
        }
        println!("largest difference after 100 steps: {worst:.2e}");
        assert!(worst < 1e-12, "{worst:e}");
    }
}
