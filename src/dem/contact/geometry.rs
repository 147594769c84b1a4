//! Contact geometry (the narrow phase): what touches, where, how deep.
//!
//! For a candidate pair (grain i, grain j seen through the periodic image n) this lists every
//! touching pair of sub-shapes as a [`Touch`]: contact point, unit normal from i to j, overlap
//! (m, positive when interpenetrating), the radius of curvature R* that Hertz contact needs,
//! and the ids of the two sub-shapes (capsule or convex piece), which key the contact's
//! history. Spheres and capsules are analytic (closest points between segments, Ericson,
//! Real-Time Collision Detection, 5.1.9); convex pieces go through parry's `contact` query.
//! A non-convex grain touches a neighbour at as many points as its sub-shapes overlap.
//!
//! **Capsule grains, fast** (`rod_lanes::rod_touches`): the world does per step what
//! [`touches`] does per pair — it turns each grain's capsules into the world frame once ([`Rod`], by
//! [`rods_of`]) — and tests only the pairs of rods its Verlet list of rod pairs holds
//! (`dem::rods`), several at once in vector lanes (`contact::rod_lanes`). The touches are
//! computed by the same operations as [`touches`]', in the same order, so the two give the
//! same touches bit for bit.

use glam::{DQuat, DVec3};
use parry3d_f64::math::Pose;
use parry3d_f64::shape::{Ball, Capsule as ParryCapsule, Shape};

use crate::dem::body::BodyShape;

/// One touching pair of sub-shapes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touch {
    /// Contact point (middle of the overlap), world, m.
    pub point: DVec3,
    /// Unit normal from i to j.
    pub normal: DVec3,
    /// Overlap, m (> 0).
    pub overlap_m: f64,
    /// Effective radius of curvature R* = R_i R_j / (R_i + R_j), m.
    pub radius_m: f64,
    /// Sub-shape ids on i and on j.
    pub feature: (u16, u16),
}

impl Touch {
    /// What the force law reads of this touch, and what its contact point keeps.
    #[inline(always)]
    pub fn overlap(&self) -> Overlap {
        Overlap {
            normal: self.normal,
            depth_m: self.overlap_m,
            radius_m: self.radius_m,
        }
    }
}

/// A touch as the force law reads it and a contact point remembers it between steps: the
/// contact point itself is not kept (the next step finds it again).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Overlap {
    /// Unit normal from i to j.
    pub normal: DVec3,
    /// Overlap, m (> 0).
    pub depth_m: f64,
    /// Effective radius of curvature R*, m.
    pub radius_m: f64,
}

/// A grain placed in the world: its shape, centroid and orientation.
#[derive(Clone, Copy)]
pub struct Placed<'a> {
    pub shape: &'a BodyShape,
    pub position: DVec3,
    pub orientation: DQuat,
    /// Radius of curvature for convex pieces, m.
    pub curvature_radius_m: f64,
}

/// Below this sin²θ between two segments, the contact point of [`segment_closest`] is blended
/// towards the middle of their overlapping stretch (about 5.7°, sin θ = 0.1).
///
/// Two nearly parallel segments side by side touch along a line. The closest points of their
/// lines lie where the lines cross, far along them, so the clamped point sits at one end of
/// the stretch, and as θ passes through zero it jumps to the other end: the force keeps its
/// size but its point moves by a rod's length in one step, a jump of torque that does work
/// no spring stored. A packing of rods compacted without friction has many such pairs; 500
/// hexapods at rest gained 1.6e-8 J per step that way (their kinetic energy was 6e-8 J),
/// which the dashpots then booked as dissipation, and the energy ledger stopped the test.
/// Blending by `w = min(1, sin²θ / PARALLEL_BLEND_SIN2)` between the crossing's point and
/// the stretch's middle (where a line contact's resultant acts) makes the point continuous in θ.
pub const PARALLEL_BLEND_SIN2: f64 = 0.01;

/// Closest points between segments p1-q1 and p2-q2: parameters (s, t) in [0, 1], the first
/// blended towards the middle of the overlapping stretch when the two are nearly parallel
/// ([`PARALLEL_BLEND_SIN2`]), so that it moves continuously as their angle does.
pub fn segment_closest(p1: DVec3, q1: DVec3, p2: DVec3, q2: DVec3) -> (f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(d1);
    let e = d2.dot(d2);
    let f = d2.dot(r);
    let eps = 1e-30;
    if a <= eps && e <= eps {
        return (0.0, 0.0);
    }
    if a <= eps {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(r);
    if e <= eps {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    // The middle of the overlapping stretch, where a line contact's resultant acts.
    let s_parallel = 0.5 * ((-c / a).clamp(0.0, 1.0) + ((b - c) / a).clamp(0.0, 1.0));
    let mut s = if denom > 1e-12 * a * e {
        let s_crossing = ((b * f - c * e) / denom).clamp(0.0, 1.0);
        let w = (denom / (a * e * PARALLEL_BLEND_SIN2)).min(1.0);
        s_parallel + w * (s_crossing - s_parallel)
    } else {
        s_parallel
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Two spheres (segments of zero length are spheres too): centres, radii.
/// Two spheres whose centres are `d` apart (from i to j) and whose radii sum to `reach`:
/// `(n, δ)`, the unit normal from i to j and the overlap depth, if they overlap. Coincident
/// centres take n = z. The one sphere–sphere test: [`touches`] and the DEM's sphere loop
/// (`dem::forces`) both call it.
#[inline(always)]
pub fn sphere_overlap(d: DVec3, reach: f64) -> Option<(DVec3, f64)> {
    let dist2 = d.length_squared();
    if dist2 >= reach * reach {
        return None;
    }
    let dist = dist2.sqrt();
    let normal = if dist > 1e-300 {
        d * dist.recip()
    } else {
        DVec3::Z
    };
    Some((normal, reach - dist))
}

fn sphere_pair(ci: DVec3, ri: f64, cj: DVec3, rj: f64, feature: (u16, u16)) -> Option<Touch> {
    let reach = ri + rj;
    let (normal, overlap) = sphere_overlap(cj - ci, reach)?;
    Some(Touch {
        point: ci + normal * (ri - 0.5 * overlap),
        normal,
        overlap_m: overlap,
        radius_m: ri * rj / reach,
        feature,
    })
}

fn capsule_world(k: &crate::grain::Capsule, x: DVec3, q: DQuat) -> (DVec3, DVec3) {
    (x + q * k.a_m, x + q * k.b_m)
}

/// A capsule of a grain turned into the world frame, relative to the grain's centroid: the
/// ends of its segment and its radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rod {
    pub a: DVec3,
    pub b: DVec3,
    pub radius_m: f64,
}

/// The rods of `capsules` turned by `q`, appended to `out` (module doc).
pub fn rods_of(capsules: &[crate::grain::Capsule], q: DQuat, out: &mut Vec<Rod>) {
    out.extend(capsules.iter().map(|k| Rod {
        a: q * k.a_m,
        b: q * k.b_m,
        radius_m: k.radius_m,
    }));
}

/// The touch of two capsules, segments p1–q1 and p2–q2 with radii r1 and r2: the spheres
/// at their closest points ([`touches`] calls it, and `rod_lanes` for lanes left to it).
pub(super) fn segment_pair(
    p1: DVec3,
    q1: DVec3,
    r1: f64,
    p2: DVec3,
    q2: DVec3,
    r2: f64,
    feature: (u16, u16),
) -> Option<Touch> {
    let (s, t) = segment_closest(p1, q1, p2, q2);
    sphere_pair(p1.lerp(q1, s), r1, p2.lerp(q2, t), r2, feature)
}

/// Every touch between `i` and `j`, appended to `out`.
pub fn touches(i: Placed, j: Placed, out: &mut Vec<Touch>) {
    use BodyShape::*;
    match (i.shape, j.shape) {
        (Sphere { radius_m: ri }, Sphere { radius_m: rj }) => {
            out.extend(sphere_pair(i.position, *ri, j.position, *rj, (0, 0)));
        }
        (Capsules(ci), Capsules(cj)) => {
            for (a, ka) in ci.iter().enumerate() {
                let (p1, q1) = capsule_world(ka, i.position, i.orientation);
                for (b, kb) in cj.iter().enumerate() {
                    let (p2, q2) = capsule_world(kb, j.position, j.orientation);
                    let feature = (a as u16, b as u16);
                    out.extend(segment_pair(
                        p1,
                        q1,
                        ka.radius_m,
                        p2,
                        q2,
                        kb.radius_m,
                        feature,
                    ));
                }
            }
        }
        (Sphere { radius_m }, Capsules(cj)) => {
            for (b, kb) in cj.iter().enumerate() {
                let (p2, q2) = capsule_world(kb, j.position, j.orientation);
                let (_, t) = segment_closest(i.position, i.position, p2, q2);
                out.extend(sphere_pair(
                    i.position,
                    *radius_m,
                    p2.lerp(q2, t),
                    kb.radius_m,
                    (0, b as u16),
                ));
            }
        }
        (Capsules(_), Sphere { .. }) => {
            let start = out.len();
            touches(j, i, out);
            for t in &mut out[start..] {
                t.normal = -t.normal;
                t.feature = (t.feature.1, t.feature.0);
            }
        }
        _ => convex_touches(i, j, out),
    }
}

/// Sub-shapes of a grain as parry shapes in the body frame.
fn parry_parts(shape: &BodyShape) -> Vec<(Box<dyn Shape>, Pose)> {
    match shape {
        BodyShape::Sphere { radius_m } => vec![(Box::new(Ball::new(*radius_m)), Pose::IDENTITY)],
        BodyShape::Capsules(caps) => caps
            .iter()
            .map(|k| {
                let s: Box<dyn Shape> = Box::new(ParryCapsule::new(k.a_m, k.b_m, k.radius_m));
                (s, Pose::IDENTITY)
            })
            .collect(),
        BodyShape::Convex(pieces) => pieces
            .iter()
            .map(|p| (Box::new(p.clone()) as Box<dyn Shape>, Pose::IDENTITY))
            .collect(),
    }
}

/// Pairs that involve convex pieces: one deepest point per pair of pieces (parry).
fn convex_touches(i: Placed, j: Placed, out: &mut Vec<Touch>) {
    let pose_i = Pose::from_parts(i.position, i.orientation);
    let pose_j = Pose::from_parts(j.position, j.orientation);
    let radius = |p: &Placed| match p.shape {
        BodyShape::Sphere { radius_m } => *radius_m,
        BodyShape::Capsules(c) => c[0].radius_m,
        BodyShape::Convex(_) => p.curvature_radius_m,
    };
    let (ri, rj) = (radius(&i), radius(&j));
    for (a, (sa, pa)) in parry_parts(i.shape).iter().enumerate() {
        for (b, (sb, pb)) in parry_parts(j.shape).iter().enumerate() {
            let c = parry3d_f64::query::contact(
                &(pose_i * *pa),
                sa.as_ref(),
                &(pose_j * *pb),
                sb.as_ref(),
                0.0,
            );
            if let Ok(Some(c)) = c
                && c.dist < 0.0
            {
                out.push(Touch {
                    point: 0.5 * (c.point1 + c.point2),
                    normal: c.normal1,
                    overlap_m: -c.dist,
                    radius_m: ri * rj / (ri + rj),
                    feature: (a as u16, b as u16),
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_segments() {
        let (s, t) = segment_closest(
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.5, -1.0, 0.3),
            DVec3::new(0.5, 1.0, 0.3),
        );
        assert!((s - 0.75).abs() < 1e-12 && (t - 0.5).abs() < 1e-12);
    }

    #[test]
    fn parallel_segments_meet_in_the_middle_of_the_overlap() {
        let (s, t) = segment_closest(
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(1.0, 0.1, 0.0),
            DVec3::new(3.0, 0.1, 0.0),
        );
        assert!((s - 0.75).abs() < 1e-12, "{s}");
        assert!((t - 0.25).abs() < 1e-12, "{t}");
    }

    /// Two rods side by side, one turned through ±1° about the normal between them: the
    /// contact point moves continuously with the angle ([`PARALLEL_BLEND_SIN2`]). Without the
    /// blend it jumped from one end of the stretch to the other as the angle changed sign.
    #[test]
    fn nearly_parallel_rods_move_their_contact_point_continuously() {
        let (p1, q1) = (DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0));
        let steps = 2000;
        let mut last: Option<DVec3> = None;
        let mut largest = 0.0f64;
        for k in 0..=steps {
            let angle = (-1.0 + 2.0 * k as f64 / steps as f64).to_radians();
            let axis = DVec3::new(angle.cos(), angle.sin(), 0.0);
            // The second rod lies 0.3 above the first, its middle shifted along it.
            let centre = DVec3::new(0.2, 0.0, 0.3);
            let (p2, q2) = (centre - axis, centre + axis);
            let t = segment_pair(p1, q1, 0.2, p2, q2, 0.2, (0, 0)).expect("they touch");
            if let Some(before) = last {
                largest = largest.max((t.point - before).length());
            }
            last = Some(t.point);
        }
        // 0.001° per step; the stretch is 1.8 long: a jump would be about 1.8.
        assert!(largest < 0.01, "the contact point jumped by {largest}");
        // Past the blend the point is the crossing's again (crossed rods, 20°).
        let axis = DVec3::new(20f64.to_radians().cos(), 20f64.to_radians().sin(), 0.0);
        let (s, _) = segment_closest(
            p1,
            q1,
            DVec3::new(0.0, 0.0, 0.3) - axis,
            DVec3::new(0.0, 0.0, 0.3) + axis,
        );
        assert!((s - 0.5).abs() < 1e-12, "{s}");
    }

    #[test]
    fn capsule_and_convex_paths_agree() {
        // Two crossed capsules through the analytic path and through parry.
        let k = |a: DVec3, b: DVec3| crate::grain::Capsule {
            a_m: a,
            b_m: b,
            radius_m: 0.2,
        };
        let si = BodyShape::Capsules(vec![k(-DVec3::X, DVec3::X)]);
        let sj = BodyShape::Capsules(vec![k(-DVec3::Y, DVec3::Y)]);
        let pi = Placed {
            shape: &si,
            position: DVec3::ZERO,
            orientation: DQuat::IDENTITY,
            curvature_radius_m: 0.2,
        };
        let pj = Placed {
            shape: &sj,
            position: DVec3::new(0.3, 0.1, 0.35),
            orientation: DQuat::IDENTITY,
            curvature_radius_m: 0.2,
        };
        let mut a = Vec::new();
        touches(pi, pj, &mut a);
        let mut b = Vec::new();
        convex_touches(pi, pj, &mut b);
        assert_eq!(a.len(), 1);
        assert_eq!(b.len(), 1);
        assert!((a[0].overlap_m - 0.05).abs() < 1e-12);
        assert!((a[0].overlap_m - b[0].overlap_m).abs() < 1e-9);
        assert!((a[0].normal - b[0].normal).length() < 1e-9);
        assert!((a[0].point - b[0].point).length() < 1e-9);
    }
}
