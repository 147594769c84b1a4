//! Contact geometry (the narrow phase): what touches, where, how deep.
//!
//! For a candidate pair (grain i, grain j seen through the periodic image n) this lists every
//! touching pair of sub-shapes as a [`Touch`]: contact point, unit normal from i to j, overlap
//! (m, positive when interpenetrating), the radius of curvature R* that Hertz contact needs,
//! and the ids of the two sub-shapes (capsule or convex piece), which key the contact's
//! history. Spheres and capsules are analytic (closest points between segments, Ericson,
//! Real-Time Collision Detection, 5.1.9; between two rods, pulled towards their middles so
//! that the contact force is the gradient of a potential, [`ROD_MIDDLE_PULL`]); convex pieces
//! go through parry's `contact` query.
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

/// The pull of two rods' closest points towards their middles, as a fraction of each rod's
/// squared length (the `ε` of [`segment_closest`]).
///
/// Two nearly parallel segments side by side touch along a line, and the distance between
/// them is the same anywhere along the stretch where they overlap: the closest points are
/// not unique there, and as the angle between the rods passes through zero they jump from
/// one end of the stretch to the other. A force at the closest points is then the gradient
/// of a potential with a kink (a V-shaped well in the angle), whose rocking grows faster as
/// it grows smaller until no time step resolves it: 500 hexapods compacted at μ = 0 and held
/// still gained 1.6e-8 J per step that way (their kinetic energy was 6e-8 J). Moving the
/// point by hand towards the middle of the stretch made it continuous but took the force off
/// any potential: 500 dolosse at 63 kPa (seed 1) then created 8.5e-7 J in 296 steps.
///
/// Adding `ε (|d₁|²(s − ½)² + |d₂|²(t − ½)²)` to the squared distance that is minimised makes
/// the problem strictly convex, so its minimiser is unique and moves smoothly, and makes the
/// rods' "distance" `D_ε = √min(...)` a potential's argument again: since the pull depends
/// only on the material points' parameters, the envelope theorem gives ∇D_ε as the force
/// along the line between the two material points found, which is what the contact law
/// applies. The kink becomes a rounded well about `ε L / (2 D)` rad wide. The price is a
/// shape change: a point `u` from a rod's middle sits `ε u² / (2 D)` further off, at most
/// `ε L² / (8 D)` at a tip (6e-4 of the radius for a rod ten radii long), and the force is
/// `|p − q| / D_ε` of the potential's gradient, that much again off unity.
pub const ROD_MIDDLE_PULL: f64 = 1e-4;

/// Closest points between segments p1-q1 and p2-q2 under the pull towards their middles
/// ([`ROD_MIDDLE_PULL`]): `(s, t, pull²)`, the parameters in [0, 1] and the squared length the
/// pull adds to the distance (the rods' `D_ε² = |p(s) − q(t)|² + pull²`). With a segment of
/// no length (a sphere's centre) nothing is pulled and the closest point is exact. The clamps
/// are Ericson's (Real-Time Collision Detection, 5.1.9), exact for this convex quadratic too.
pub fn segment_closest(p1: DVec3, q1: DVec3, p2: DVec3, q2: DVec3) -> (f64, f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(d1);
    let e = d2.dot(d2);
    let f = d2.dot(r);
    let eps = 1e-30;
    if a <= eps && e <= eps {
        return (0.0, 0.0, 0.0);
    }
    if a <= eps {
        return (0.0, (f / e).clamp(0.0, 1.0), 0.0);
    }
    let c = d1.dot(r);
    if e <= eps {
        return ((-c / a).clamp(0.0, 1.0), 0.0, 0.0);
    }
    let b = d1.dot(d2);
    // |r + s d1 − t d2|² + ε a (s − ½)² + ε e (t − ½)²: the distance's quadratic with
    // a, e, c, f pulled.
    let ap = a * (1.0 + ROD_MIDDLE_PULL);
    let ep = e * (1.0 + ROD_MIDDLE_PULL);
    let cp = c - 0.5 * ROD_MIDDLE_PULL * a;
    let fp = f + 0.5 * ROD_MIDDLE_PULL * e;
    let denom = ap * ep - b * b;
    let mut s = ((b * fp - cp * ep) / denom).clamp(0.0, 1.0);
    let mut t = (b * s + fp) / ep;
    if t < 0.0 {
        t = 0.0;
        s = (-cp / ap).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - cp) / ap).clamp(0.0, 1.0);
    }
    let (us, ut) = (s - 0.5, t - 0.5);
    (s, t, ROD_MIDDLE_PULL * (a * us * us + e * ut * ut))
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
/// at their closest points, at the rods' distance `D_ε` ([`segment_closest`]; [`touches`]
/// calls it, and `rod_lanes` for lanes left to it). The normal is the line between the two
/// points, the overlap `r1 + r2 − D_ε`.
pub(super) fn segment_pair(
    p1: DVec3,
    q1: DVec3,
    r1: f64,
    p2: DVec3,
    q2: DVec3,
    r2: f64,
    feature: (u16, u16),
) -> Option<Touch> {
    let (s, t, pull2) = segment_closest(p1, q1, p2, q2);
    let ci = p1.lerp(q1, s);
    let reach = r1 + r2;
    let d = p2.lerp(q2, t) - ci;
    let dist2 = d.length_squared();
    let far2 = dist2 + pull2;
    if far2 >= reach * reach {
        return None;
    }
    let dist = dist2.sqrt();
    let normal = if dist > 1e-300 {
        d * dist.recip()
    } else {
        DVec3::Z
    };
    let overlap = reach - far2.sqrt();
    Some(Touch {
        point: ci + normal * (r1 - 0.5 * overlap),
        normal,
        overlap_m: overlap,
        radius_m: r1 * r2 / reach,
        feature,
    })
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
                let (_, t, _) = segment_closest(i.position, i.position, p2, q2);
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

    /// `|p(s) − q(t)|² + pull²`, the quantity [`segment_closest`] minimises.
    fn pulled(p1: DVec3, q1: DVec3, p2: DVec3, q2: DVec3, s: f64, t: f64) -> f64 {
        let (a, e) = ((q1 - p1).length_squared(), (q2 - p2).length_squared());
        p1.lerp(q1, s).distance_squared(p2.lerp(q2, t))
            + ROD_MIDDLE_PULL * (a * (s - 0.5).powi(2) + e * (t - 0.5).powi(2))
    }

    #[test]
    fn crossing_segments_meet_where_their_lines_cross() {
        let (p1, q1) = (DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0));
        let (p2, q2) = (DVec3::new(0.5, -1.0, 0.3), DVec3::new(0.5, 1.0, 0.3));
        let (s, t, pull2) = segment_closest(p1, q1, p2, q2);
        // The pull moves the crossing's point by about ε of the way to the middle.
        assert!((s - 0.75).abs() < 2.0 * ROD_MIDDLE_PULL, "{s}");
        assert!((t - 0.5).abs() < 1e-12, "{t}");
        let want = ROD_MIDDLE_PULL * (4.0 * (s - 0.5).powi(2) + 4.0 * (t - 0.5).powi(2));
        assert!((pull2 - want).abs() < 1e-15, "{pull2} {want}");
    }

    #[test]
    fn parallel_segments_meet_at_the_point_of_the_overlap_nearest_both_middles() {
        let (s, t, _) = segment_closest(
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(1.0, 0.1, 0.0),
            DVec3::new(3.0, 0.1, 0.0),
        );
        assert!((s - 0.75).abs() < 1e-3, "{s}");
        assert!((t - 0.25).abs() < 1e-3, "{t}");
    }

    /// The clamped closed form is the minimum of the pulled distance over the square of
    /// parameters: no point of a fine grid, nor of a small neighbourhood, is lower (random
    /// pairs, and pairs within a degree of parallel, where the pull decides).
    #[test]
    fn the_closest_points_minimise_the_pulled_distance() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for k in 0..400 {
            let v = |n: &mut dyn FnMut() -> f64| DVec3::new(n(), n(), n());
            let p1 = v(&mut next);
            let q1 = p1 + v(&mut next);
            let (p2, q2) = if k % 2 == 0 {
                let p2 = p1 + v(&mut next) * 0.6;
                (p2, p2 + v(&mut next))
            } else {
                let shift = v(&mut next) * 0.4;
                let tilt = v(&mut next) * 0.02 * (q1 - p1).length();
                (p1 + shift, q1 + shift + tilt + (q1 - p1) * next())
            };
            let (s, t, pull2) = segment_closest(p1, q1, p2, q2);
            let best = pulled(p1, q1, p2, q2, s, t);
            assert!(
                (best - (p1.lerp(q1, s).distance_squared(p2.lerp(q2, t)) + pull2)).abs() < 1e-14
            );
            let n = 200;
            for i in 0..=n {
                for j in 0..=n {
                    let (si, tj) = (i as f64 / n as f64, j as f64 / n as f64);
                    let other = pulled(p1, q1, p2, q2, si, tj);
                    assert!(
                        best <= other + 1e-13,
                        "case {k}: ({s}, {t}) {best} > ({si}, {tj}) {other}"
                    );
                }
            }
            for (ds, dt) in [
                (1e-6, 0.0),
                (-1e-6, 0.0),
                (0.0, 1e-6),
                (0.0, -1e-6),
                (1e-6, -1e-6),
            ] {
                let (si, tj) = ((s + ds).clamp(0.0, 1.0), (t + dt).clamp(0.0, 1.0));
                assert!(best <= pulled(p1, q1, p2, q2, si, tj) + 1e-15, "case {k}");
            }
        }
    }

    /// The work of the contact force and torque on one rod carried round a closed path by the
    /// other — rocking it through parallel, pressing and lifting it, sliding it along — is
    /// zero, as a potential's gradient's is; and the torque is continuous through parallel.
    /// The force is `|p − q| / D_ε` of the gradient (the pull's doc), so the loop may miss
    /// zero by that much of the energy that went round; the old contact point, blended by
    /// hand towards the middle of the stretch, missed it by some tenths.
    #[test]
    fn the_contact_of_two_rods_does_no_work_round_a_closed_path() {
        let (p1, q1, r) = (DVec3::new(-1.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0), 0.2);
        let k = 1.0e4;
        let place = |tau: f64| {
            let w = std::f64::consts::TAU * tau;
            let angle = 2f64.to_radians() * w.sin();
            let centre = DVec3::new(0.3 + 0.2 * (2.0 * w).sin(), 0.0, 0.392 - 0.006 * w.cos());
            (centre, DQuat::from_rotation_y(-angle))
        };
        let touch = |(centre, q): (DVec3, DQuat)| {
            let half = q * DVec3::X;
            segment_pair(p1, q1, r, centre - half, centre + half, r, (0, 0))
        };
        let steps = 40_000;
        let (mut work, mut flow, mut most) = (0.0, 0.0, 0.0f64);
        let (mut torque_step, mut torque_most) = (0.0f64, 0.0f64);
        let mut last_torque: Option<DVec3> = None;
        for n in 0..steps {
            let (a, b) = (
                place(n as f64 / steps as f64),
                place((n + 1) as f64 / steps as f64),
            );
            let mid = place((n as f64 + 0.5) / steps as f64);
            let Some(t) = touch(mid) else { continue };
            // On the second rod: k δ along the normal from the first to it, at the point.
            let force = t.normal * (k * t.overlap_m);
            let torque = (t.point - mid.0).cross(force);
            let turn = (b.1 * a.1.inverse()).to_scaled_axis();
            let dw = force.dot(b.0 - a.0) + torque.dot(turn);
            work += dw;
            flow += dw.abs();
            most = most.max(0.5 * k * t.overlap_m * t.overlap_m);
            if let Some(before) = last_torque {
                torque_step = torque_step.max((torque - before).length());
            }
            torque_most = torque_most.max(torque.length());
            last_torque = Some(torque);
        }
        assert!(
            most > 0.0 && flow > most,
            "the path must press the rods: {most} {flow}"
        );
        // 1 − |p − q| / D_ε ≤ ε (u₁² + u₂²) / (2 D²) ≤ ε (1 + 1) / (2 · 0.38²) here.
        let bound = ROD_MIDDLE_PULL * 2.0 / (2.0 * 0.38 * 0.38);
        assert!(
            work.abs() <= bound * flow,
            "work round the loop {work:.3e} J of {flow:.3e} J"
        );
        // 2° of rocking in 10,000 steps: a jump between the ends of the stretch would move
        // the torque by about its largest value in one step.
        assert!(
            torque_step < 0.05 * torque_most,
            "{torque_step} of {torque_most}"
        );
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
        // Parry finds the exact closest points; the analytic path pulls them towards the rods'
        // middles (by about ε of the way: 1.5e-5 here) and measures the pulled distance.
        let (_, _, pull2) = segment_closest(
            -DVec3::X,
            DVec3::X,
            pj.position - DVec3::Y,
            pj.position + DVec3::Y,
        );
        assert!((b[0].overlap_m - 0.05).abs() < 1e-9);
        let shift = b[0].overlap_m - a[0].overlap_m;
        assert!(
            shift > 0.0 && shift < pull2 / (2.0 * 0.35) + 1e-8,
            "{shift} {pull2}"
        );
        assert!((a[0].normal - b[0].normal).length() < 1e-4);
        assert!((a[0].point - b[0].point).length() < 1e-4);
    }
}
