//! The touch of two capsules, [`ROD_LANES`] pairs of rods at once: the closest points of
//! their segments (Ericson, Real-Time Collision Detection, 5.1.9) and the test of the spheres
//! there, written without branches so the compiler turns the lane loop into vector
//! instructions (AVX2 where the processor has it, chosen at run time), as the force law's
//! lanes are (`law::ContactModel::force_lanes`).
//!
//! Per lane it does the operations of the scalar path ([`super::geometry::segment_closest`],
//! then the sphere test of `segment_pair`) in the same order, so it gives the same bits;
//! its clamps and cases (parallel segments, a closest point past an end) are selects,
//! computed for every lane. A lane whose segment has no length (the scalar path's own cases)
//! is left to the scalar path ([`RodLanesOut::exact`]).

use glam::DVec3;

#[cfg(doc)]
use super::geometry::touches;
use super::geometry::{ROD_MIDDLE_PULL, Rod, Touch, segment_pair};

/// Rod pairs a set of lanes holds.
pub const ROD_LANES: usize = 4;

/// The two segments p1–q1 and p2–q2 and the radii of each lane.
#[derive(Debug, Clone, Copy, Default)]
pub struct RodLanes {
    p1: [[f64; ROD_LANES]; 3],
    q1: [[f64; ROD_LANES]; 3],
    p2: [[f64; ROD_LANES]; 3],
    q2: [[f64; ROD_LANES]; 3],
    r1: [f64; ROD_LANES],
    r2: [f64; ROD_LANES],
}

/// What the lanes found: per lane whether the capsules touch, and where and how.
#[derive(Debug, Clone, Copy, Default)]
pub struct RodLanesOut {
    /// The lane's result is the scalar path's (its segments have length).
    pub exact: [bool; ROD_LANES],
    pub touch: [bool; ROD_LANES],
    point: [[f64; ROD_LANES]; 3],
    normal: [[f64; ROD_LANES]; 3],
    pub overlap: [f64; ROD_LANES],
    pub radius: [f64; ROD_LANES],
}

impl RodLanes {
    /// Put the pair p1–q1 (radius r1), p2–q2 (radius r2) in lane `l`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn set(&mut self, l: usize, p1: DVec3, q1: DVec3, r1: f64, p2: DVec3, q2: DVec3, r2: f64) {
        for k in 0..3 {
            self.p1[k][l] = p1[k];
            self.q1[k][l] = q1[k];
            self.p2[k][l] = p2[k];
            self.q2[k][l] = q2[k];
        }
        self.r1[l] = r1;
        self.r2[l] = r2;
    }
}

impl RodLanes {
    /// Lane `l`'s segments and radii.
    fn ends(&self, l: usize) -> (DVec3, DVec3, f64, DVec3, DVec3, f64) {
        let v = |m: &[[f64; ROD_LANES]; 3]| DVec3::new(m[0][l], m[1][l], m[2][l]);
        let (p1, q1, p2, q2) = (v(&self.p1), v(&self.q1), v(&self.p2), v(&self.q2));
        (p1, q1, self.r1[l], p2, q2, self.r2[l])
    }
}

/// Rod pairs gathered into lanes across grain pairs, each run when the lanes are full: the
/// touches come out in the order the pairs went in, each with the tag it came with (the grain
/// pair's place in its run).
#[derive(Debug, Clone, Default)]
pub struct RodBatch {
    lanes: RodLanes,
    out: RodLanesOut,
    tags: [(u32, u16, u16); ROD_LANES],
    count: usize,
}

impl RodBatch {
    /// Add the pair p1–q1 (rod `a`, radius r1), p2–q2 (rod `b`, radius r2) of grain pair
    /// `tag`; the touches of a full set of lanes go to `found`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        tag: u32,
        (a, b): (u16, u16),
        (p1, q1, r1): (DVec3, DVec3, f64),
        (p2, q2, r2): (DVec3, DVec3, f64),
        found: &mut Vec<(u32, Touch)>,
    ) {
        self.lanes.set(self.count, p1, q1, r1, p2, q2, r2);
        self.tags[self.count] = (tag, a, b);
        self.count += 1;
        if self.count == ROD_LANES {
            self.flush(found);
        }
    }

    /// Run the lanes that hold pairs (those past them keep what they held: computed, never
    /// read), their touches to `found`.
    pub fn flush(&mut self, found: &mut Vec<(u32, Touch)>) {
        if self.count == 0 {
            return;
        }
        rod_lanes(&self.lanes, &mut self.out);
        let o = &self.out;
        for (l, &(tag, a, b)) in self.tags[..self.count].iter().enumerate() {
            if !o.exact[l] {
                let (p1, q1, r1, p2, q2, r2) = self.lanes.ends(l);
                if let Some(t) = segment_pair(p1, q1, r1, p2, q2, r2, (a, b)) {
                    found.push((tag, t));
                }
            } else if o.touch[l] {
                found.push((
                    tag,
                    Touch {
                        point: o.point(l),
                        normal: o.normal(l),
                        overlap_m: o.overlap[l],
                        radius_m: o.radius[l],
                        feature: (a, b),
                    },
                ));
            }
        }
        self.count = 0;
    }
}

/// The touches between capsule grains at `xi` and `xj` with rods `ri` and `rj` by the rod
/// pairs `list` (rod of i, rod of j; the Verlet list of `dem::rods`): the fast twin of
/// [`touches`] (`geometry`'s module doc). The pairs go into `batch`, whose lanes hand each full set's
/// touches, tagged `tag`, to `found` in the list's order (flush it after the last grain pair).
#[allow(clippy::too_many_arguments)]
pub fn rod_touches(
    xi: DVec3,
    ri: &[Rod],
    xj: DVec3,
    rj: &[Rod],
    list: &[(u16, u16)],
    tag: u32,
    batch: &mut RodBatch,
    found: &mut Vec<(u32, Touch)>,
) {
    for &(a, b) in list {
        let (ka, kb) = (&ri[a as usize], &rj[b as usize]);
        batch.push(
            tag,
            (a, b),
            (xi + ka.a, xi + ka.b, ka.radius_m),
            (xj + kb.a, xj + kb.b, kb.radius_m),
            found,
        );
    }
}

impl RodLanesOut {
    pub fn point(&self, l: usize) -> DVec3 {
        DVec3::new(self.point[0][l], self.point[1][l], self.point[2][l])
    }
    pub fn normal(&self, l: usize) -> DVec3 {
        DVec3::new(self.normal[0][l], self.normal[1][l], self.normal[2][l])
    }
}

/// The touches of every lane (module doc); every lane of `out` is overwritten.
pub fn rod_lanes(lanes: &RodLanes, out: &mut RodLanesOut) {
    #[cfg(target_arch = "x86_64")]
    if crate::math::has_avx2() {
        #[target_feature(enable = "avx2")]
        fn avx2(lanes: &RodLanes, out: &mut RodLanesOut) {
            lane_loop(lanes, out)
        }
        // SAFETY: the processor has AVX2.
        return unsafe { avx2(lanes, out) };
    }
    lane_loop(lanes, out)
}

/// `x` clamped to [0, 1] as `f64::clamp` does it (a NaN stays NaN).
#[inline(always)]
fn clamp01(x: f64) -> f64 {
    let x = if x < 0.0 { 0.0 } else { x };
    if x > 1.0 { 1.0 } else { x }
}

#[inline(always)]
fn lane_loop(a: &RodLanes, o: &mut RodLanesOut) {
    for l in 0..ROD_LANES {
        let v = |m: &[[f64; ROD_LANES]; 3]| DVec3::new(m[0][l], m[1][l], m[2][l]);
        let (p1, q1, p2, q2) = (v(&a.p1), v(&a.q1), v(&a.p2), v(&a.q2));
        // segment_closest, its branches as selects.
        let d1 = q1 - p1;
        let d2 = q2 - p2;
        let r = p1 - p2;
        let aa = d1.dot(d1);
        let e = d2.dot(d2);
        let f = d2.dot(r);
        let eps = 1e-30;
        o.exact[l] = aa > eps && e > eps;
        let c = d1.dot(r);
        let b = d1.dot(d2);
        let ap = aa * (1.0 + ROD_MIDDLE_PULL);
        let ep = e * (1.0 + ROD_MIDDLE_PULL);
        let cp = c - 0.5 * ROD_MIDDLE_PULL * aa;
        let fp = f + 0.5 * ROD_MIDDLE_PULL * e;
        let denom = ap * ep - b * b;
        let s0 = clamp01((b * fp - cp * ep) / denom);
        let t0 = (b * s0 + fp) / ep;
        let (s, t) = if t0 < 0.0 {
            (clamp01(-cp / ap), 0.0)
        } else if t0 > 1.0 {
            (clamp01((b - cp) / ap), 1.0)
        } else {
            (s0, t0)
        };
        let (us, ut) = (s - 0.5, t - 0.5);
        let pull2 = ROD_MIDDLE_PULL * (aa * us * us + e * ut * ut);
        // segment_pair's spheres at the closest points, at the distance D_ε.
        let (r1, r2) = (a.r1[l], a.r2[l]);
        let ci = p1.lerp(q1, s);
        let cj = p2.lerp(q2, t);
        let reach = r1 + r2;
        let d = cj - ci;
        let dist2 = d.length_squared();
        let far2 = dist2 + pull2;
        o.touch[l] = far2 < reach * reach;
        let dist = dist2.sqrt();
        let normal = if dist > 1e-300 {
            d * dist.recip()
        } else {
            DVec3::Z
        };
        let overlap = reach - far2.sqrt();
        let point = ci + normal * (r1 - 0.5 * overlap);
        for k in 0..3 {
            o.point[k][l] = point[k];
            o.normal[k][l] = normal[k];
        }
        o.overlap[l] = overlap;
        o.radius[l] = r1 * r2 / reach;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every lane gives the scalar path's touch bit for bit: random segments, and the cases
    /// (parallel, meeting past an end, crossing, touching end to end, no length).
    #[test]
    fn the_lanes_are_the_scalar_touch() {
        let mut seed = 99u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut cases: Vec<[DVec3; 4]> = Vec::new();
        for _ in 0..4000 {
            let v = |n: &mut dyn FnMut() -> f64| DVec3::new(n(), n(), n());
            let p1 = v(&mut next);
            let q1 = p1 + v(&mut next);
            let p2 = p1 + v(&mut next) * 0.6;
            let q2 = p2 + v(&mut next);
            cases.push([p1, q1, p2, q2]);
            // Parallel to the first, shifted.
            let s = v(&mut next) * 0.3;
            cases.push([p1, q1, p1 + s, q1 + s + (q1 - p1) * next()]);
        }
        let x = DVec3::X;
        cases.push([DVec3::ZERO, x, 1.2 * x, 2.0 * x]);
        cases.push([DVec3::ZERO, x, DVec3::ZERO, DVec3::Y]);
        cases.push([DVec3::ZERO, DVec3::ZERO, 0.1 * x, DVec3::Y]);
        cases.push([DVec3::ZERO, x, 0.5 * x, 0.5 * x]);
        let (mut lanes, mut out) = (RodLanes::default(), RodLanesOut::default());
        let (mut touched, mut scalar_lanes) = (0, 0);
        for chunk in cases.chunks(ROD_LANES) {
            for (l, c) in chunk.iter().enumerate() {
                lanes.set(l, c[0], c[1], 0.2, c[2], c[3], 0.15);
            }
            rod_lanes(&lanes, &mut out);
            for (l, c) in chunk.iter().enumerate() {
                let want = segment_pair(c[0], c[1], 0.2, c[2], c[3], 0.15, (0, 0));
                if !out.exact[l] {
                    scalar_lanes += 1;
                    continue;
                }
                let got = out.touch[l].then(|| Touch {
                    point: out.point(l),
                    normal: out.normal(l),
                    overlap_m: out.overlap[l],
                    radius_m: out.radius[l],
                    feature: (0, 0),
                });
                assert_eq!(got, want, "{c:?}");
                touched += usize::from(got.is_some());
            }
        }
        assert!(touched > 1000, "{touched}");
        assert_eq!(scalar_lanes, 2);
    }
}
