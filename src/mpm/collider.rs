//! Colliders: signed distance fields with a velocity field, and Coulomb friction at contact.
//!
//! Convention: `φ(x) > 0` where material may be, `φ(x) < 0` inside the solid. Shapes are
//! defined in the collider's frame at t = 0 and carried by its motion: static, translating at
//! a velocity, rotating about an axis at a constant rate (the drum), or tilting about an axis
//! at a rate between two times (the slope). A grid node inside a collider (φ < 0) that moves
//! into it (`v_rel · n < 0`, n = ∇φ) loses its normal relative velocity and its tangential one
//! by friction μ: it sticks if `|v_t| ≤ μ |v_n|`, else slips with `|v_t|` reduced by
//! `μ |v_n|`; a node moving away separates freely.

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// A solid shape (collider frame), φ > 0 outside the solid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// The half-space behind a plane: material on the side the normal points to.
    Plane { point_m: [f64; 3], normal: [f64; 3] },
    /// A box: `inside = true` keeps material inside it (a container), false outside (an obstacle).
    Box {
        center_m: [f64; 3],
        half_extents_m: [f64; 3],
        inside: bool,
    },
    /// A cylinder with end caps: `inside = true` is a closed drum.
    Cylinder {
        center_m: [f64; 3],
        axis: [f64; 3],
        radius_m: f64,
        half_length_m: f64,
        inside: bool,
    },
}

impl Shape {
    /// Signed distance (m) at `x` (collider frame).
    pub fn sdf(&self, x: DVec3) -> f64 {
        match self {
            Self::Plane { point_m, normal } => {
                let n = DVec3::from_array(*normal).normalize();
                (x - DVec3::from_array(*point_m)).dot(n)
            }
            Self::Box {
                center_m,
                half_extents_m,
                inside,
            } => {
                let d =
                    (x - DVec3::from_array(*center_m)).abs() - DVec3::from_array(*half_extents_m);
                // Distance outside the box surface (positive outside), exact.
                let outside = d.max(DVec3::ZERO).length() + d.max_element().min(0.0);
                if *inside { -outside } else { outside }
            }
            Self::Cylinder {
                center_m,
                axis,
                radius_m,
                half_length_m,
                inside,
            } => {
                let a = DVec3::from_array(*axis).normalize();
                let r = x - DVec3::from_array(*center_m);
                let along = r.dot(a);
                let radial = (r - a * along).length();
                let d = glam::DVec2::new(radial - radius_m, along.abs() - half_length_m);
                let outside = d.max(glam::DVec2::ZERO).length() + d.max_element().min(0.0);
                if *inside { -outside } else { outside }
            }
        }
    }

    /// Outward normal of the free space (∇φ) by central differences.
    pub fn normal(&self, x: DVec3, h: f64) -> DVec3 {
        normal_of(|x| self.sdf(x), x, h)
    }
}

/// How a collider moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    Static,
    Translating {
        velocity_ms: [f64; 3],
    },
    Rotating {
        center_m: [f64; 3],
        axis: [f64; 3],
        rate_deg_per_s: f64,
    },
    /// Rotation about the axis at `rate_deg_per_s` from `start_s` until `stop_s`.
    Tilting {
        center_m: [f64; 3],
        axis: [f64; 3],
        rate_deg_per_s: f64,
        start_s: f64,
        stop_s: f64,
    },
}

impl Motion {
    /// The rigid map collider frame → world at time t: (rotation, centre, translation), and
    /// the angular velocity (rad/s) and translation velocity.
    fn state(&self, t: f64) -> (DQuat, DVec3, DVec3, DVec3, DVec3) {
        match self {
            Self::Static => (
                DQuat::IDENTITY,
                DVec3::ZERO,
                DVec3::ZERO,
                DVec3::ZERO,
                DVec3::ZERO,
            ),
            Self::Translating { velocity_ms } => {
                let v = DVec3::from_array(*velocity_ms);
                (DQuat::IDENTITY, DVec3::ZERO, v * t, DVec3::ZERO, v)
            }
            Self::Rotating {
                center_m,
                axis,
                rate_deg_per_s,
            } => {
                let a = DVec3::from_array(*axis).normalize();
                let w = rate_deg_per_s.to_radians();
                (
                    DQuat::from_axis_angle(a, w * t),
                    DVec3::from_array(*center_m),
                    DVec3::ZERO,
                    a * w,
                    DVec3::ZERO,
                )
            }
            Self::Tilting {
                center_m,
                axis,
                rate_deg_per_s,
                start_s,
                stop_s,
            } => {
                let a = DVec3::from_array(*axis).normalize();
                let w = rate_deg_per_s.to_radians();
                let active = t > *start_s && t < *stop_s;
                let angle = w * (t.clamp(*start_s, *stop_s) - start_s);
                (
                    DQuat::from_axis_angle(a, angle),
                    DVec3::from_array(*center_m),
                    DVec3::ZERO,
                    if active { a * w } else { DVec3::ZERO },
                    DVec3::ZERO,
                )
            }
        }
    }

    /// The map collider frame → world at time t: `x ↦ q (x − c) + c + d`, as (q, c, d).
    pub fn transform(&self, t: f64) -> (DQuat, DVec3, DVec3) {
        let (q, c, d, _, _) = self.state(t);
        (q, c, d)
    }

    /// The rotation angle (degrees) at time t (0 for translations).
    pub fn angle_deg(&self, t: f64) -> f64 {
        let (q, ..) = self.state(t);
        q.to_axis_angle().1.to_degrees()
    }
}

/// A collider: shape, motion and wall friction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Collider {
    pub shape: Shape,
    #[serde(default = "static_motion")]
    pub motion: Motion,
    /// Coulomb friction coefficient at the wall (`inf`: sticky).
    pub friction: f64,
}

fn static_motion() -> Motion {
    Motion::Static
}

impl Collider {
    /// Apply the collider to a grid node velocity (module doc) at time `t`
    /// ([`Collider::at`] for many nodes).
    pub fn collide(&self, x: DVec3, t: f64, h: f64, v: DVec3) -> DVec3 {
        self.at(t).collide(x, h, v)
    }

    /// The collider at time `t`: its pose and velocity worked out once for the nodes of a
    /// step (per node, a rotating or tilting collider's pose took a sine and a cosine).
    pub fn at(&self, t: f64) -> Placed<'_> {
        let (q, c, d, w, vt) = self.motion.state(t);
        Placed {
            collider: self,
            plane: match self.shape {
                Shape::Plane { point_m, normal } => Some((
                    DVec3::from_array(point_m),
                    DVec3::from_array(normal).normalize(),
                )),
                _ => None,
            },
            q,
            q_inv: q.inverse(),
            turned: q != DQuat::IDENTITY,
            c,
            d,
            w,
            vt,
        }
    }
}

/// A [`Collider`] at one time ([`Collider::at`]): the map collider frame → world
/// `x ↦ q (x − c) + c + d`, the angular velocity `w` and the translation velocity `vt`.
#[derive(Debug, Clone, Copy)]
pub struct Placed<'a> {
    collider: &'a Collider,
    /// A plane's point and unit normal, normalised once (`Shape::sdf` normalises the
    /// normal at each call: a root and a division a node, two thirds of the collider's time
    /// in the bench).
    plane: Option<(DVec3, DVec3)>,
    q: DQuat,
    q_inv: DQuat,
    /// Whether q turns at all (a static or translating collider's does not: its rotations
    /// are skipped, which gives the same numbers).
    turned: bool,
    c: DVec3,
    d: DVec3,
    w: DVec3,
    vt: DVec3,
}

impl Placed<'_> {
    /// Apply the collider to a grid node velocity `v` at `x` (module doc), the normal by
    /// differences of step `h` (a plane's is its unit normal). The normal (six more SDF
    /// evaluations) is only computed for nodes inside the solid. Inlined into the grid
    /// update's loop, which it otherwise slows by a call a node.
    #[inline(always)]
    pub fn collide(&self, x: DVec3, h: f64, v: DVec3) -> DVec3 {
        let r = x - self.d - self.c;
        // World → collider frame: x0 = qᵀ (x − d − c) + c.
        let local = if self.turned { self.q_inv * r } else { r } + self.c;
        if self.sdf(local) > 0.0 {
            return v;
        }
        // A plane's normal is its own unit normal: by differences of its SDF it came out
        // the same to round-off, for six SDF evaluations and a normalisation a node inside.
        let n = match self.plane {
            Some((_, n)) => n,
            None => self.collider.shape.normal(local, h),
        };
        let n = if self.turned { self.q * n } else { n };
        if n == DVec3::ZERO {
            return v;
        }
        friction_response(v, self.vt + self.w.cross(r), n, self.collider.friction)
    }

    /// The shape's signed distance at `x` (collider frame): `Shape::sdf`'s numbers.
    #[inline(always)]
    fn sdf(&self, x: DVec3) -> f64 {
        match self.plane {
            Some((p, n)) => (x - p).dot(n),
            None => self.collider.shape.sdf(x),
        }
    }
}

/// The outward normal ∇φ of `sdf` at `x` by central differences of step `h`.
#[inline(always)]
fn normal_of(sdf: impl Fn(DVec3) -> f64, x: DVec3, h: f64) -> DVec3 {
    let g = DVec3::new(
        sdf(x + DVec3::X * h) - sdf(x - DVec3::X * h),
        sdf(x + DVec3::Y * h) - sdf(x - DVec3::Y * h),
        sdf(x + DVec3::Z * h) - sdf(x - DVec3::Z * h),
    );
    g.normalize_or_zero()
}

/// Coulomb response of a velocity `v` against a wall moving at `vc` with normal `n`.
pub fn friction_response(v: DVec3, vc: DVec3, n: DVec3, mu: f64) -> DVec3 {
    let rel = v - vc;
    let vn = rel.dot(n);
    if vn >= 0.0 {
        return v;
    }
    let vt = rel - n * vn;
    let lt = vt.length();
    if mu.is_infinite() || lt <= -mu * vn {
        return vc;
    }
    vc + vt * (1.0 + mu * vn / lt)
}

/// A rotation matrix for the axis-angle (helper for scenes).
pub fn rotation(axis: DVec3, deg: f64) -> DMat3 {
    DMat3::from_axis_angle(axis.normalize(), deg.to_radians())
}

impl Shape {
    /// Wireframe of the shape (collider frame) for display: line strips, m.
    pub fn wireframe(&self, extent_m: f64) -> Vec<Vec<DVec3>> {
        match self {
            Self::Plane { point_m, normal } => {
                let n = DVec3::from_array(*normal).normalize();
                let p = DVec3::from_array(*point_m);
                let u = n.any_orthonormal_vector();
                let v = n.cross(u);
                let e = extent_m;
                vec![vec![
                    p + (u + v) * e,
                    p + (u - v) * e,
                    p - (u + v) * e,
                    p - (u - v) * e,
                    p + (u + v) * e,
                ]]
            }
            Self::Box {
                center_m,
                half_extents_m,
                ..
            } => {
                let c = DVec3::from_array(*center_m);
                let h = DVec3::from_array(*half_extents_m);
                let corner = |i: u32| {
                    c + h * DVec3::new(
                        if i & 1 == 0 { -1.0 } else { 1.0 },
                        if i & 2 == 0 { -1.0 } else { 1.0 },
                        if i & 4 == 0 { -1.0 } else { 1.0 },
                    )
                };
                let edges = [
                    (0, 1),
                    (2, 3),
                    (4, 5),
                    (6, 7),
                    (0, 2),
                    (1, 3),
                    (4, 6),
                    (5, 7),
                    (0, 4),
                    (1, 5),
                    (2, 6),
                    (3, 7),
                ];
                edges
                    .iter()
                    .map(|&(a, b)| vec![corner(a), corner(b)])
                    .collect()
            }
            Self::Cylinder {
                center_m,
                axis,
                radius_m,
                half_length_m,
                ..
            } => {
                let c = DVec3::from_array(*center_m);
                let a = DVec3::from_array(*axis).normalize();
                let u = a.any_orthonormal_vector();
                let v = a.cross(u);
                let ring = |z: f64| -> Vec<DVec3> {
                    (0..=48)
                        .map(|k| {
                            let t = std::f64::consts::TAU * k as f64 / 48.0;
                            c + a * z + (u * t.cos() + v * t.sin()) * *radius_m
                        })
                        .collect()
                };
                let mut out = vec![ring(-half_length_m), ring(*half_length_m)];
                for k in 0..8 {
                    let t = std::f64::consts::TAU * k as f64 / 8.0;
                    let r = (u * t.cos() + v * t.sin()) * *radius_m;
                    out.push(vec![c + r - a * *half_length_m, c + r + a * *half_length_m]);
                }
                out
            }
        }
    }
}
