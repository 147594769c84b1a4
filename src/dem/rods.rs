//! Capsule grains' narrow phase, kept lean: each grain's rods turned into the world frame once
//! a step, and a Verlet list of *rod* pairs, not only of grain pairs.
//!
//! A hexapod meets a neighbour through nine pairs of rods, a dodecafang through 36, and in a
//! dense packing a few of them touch (docs/perf.md, "DEM"). At each rebuild of the grain
//! pairs ([`super::broad`]), every pair of capsule grains keeps the pairs of rods whose
//! segments lie within `r_a + r_b + margin` of each other (closest points of two segments,
//! Ericson, Real-Time Collision Detection, 5.1.9), in feature order; a grain pair with none
//! and no contact left to release is dropped. Between rebuilds the force loop tests only
//! those rod pairs.
//!
//! Why no touch is missed: the world rebuilds when `2 w + 3 ε ρ ≥ margin`, where `w` bounds
//! how far any point of a grain's surface has moved (its centre's displacement plus its
//! turn times its reach) and `ε ρ` how far the cell's strain has moved an image. That bound
//! holds for every pair of surface points, so for the closest points of two rods as much as
//! for two bounding spheres: a rod pair further apart than the margin at a rebuild cannot
//! touch before the next one. The touches found are computed by the same expressions as the
//! plain narrow phase ([`super::contact::geometry::touches`]), so the two give the same
//! contacts bit for bit (`World::plain_narrow_phase` runs the plain one; a test compares
//! them on a sheared periodic packing of hexapods and of dodecafangs).

use glam::DVec3;

use super::body::{Body, BodyShape, GrainKind};
use super::broad::PairKey;
use super::contact::geometry::{Rod, rods_of, segment_closest};

/// Each capsule grain's rods this step, and the rod pairs each grain pair may touch by.
#[derive(Debug, Clone, Default)]
pub(super) struct RodList {
    /// Body `b`'s rods are `rods[rod_start[b]..rod_start[b + 1]]` (empty when no grain kind is
    /// made of capsules, or the plain narrow phase runs).
    pub rods: Vec<Rod>,
    pub rod_start: Vec<u32>,
    /// Grain pair `k`'s rod pairs are `rod_pairs[pair_start[k]..pair_start[k + 1]]`, as
    /// (rod of i, rod of j); empty when the list is not kept.
    pub rod_pairs: Vec<(u16, u16)>,
    pub pair_start: Vec<u32>,
}

impl RodList {
    /// Whether any grain kind is a union of capsules.
    pub fn wanted(kinds: &[GrainKind]) -> bool {
        kinds
            .iter()
            .any(|k| matches!(k.shape, BodyShape::Capsules(_)))
    }

    /// Turn every capsule grain's rods to its orientation now (none for other grains).
    pub fn turn(&mut self, kinds: &[GrainKind], bodies: &[Body]) {
        self.rods.clear();
        self.rod_start.clear();
        for b in bodies {
            self.rod_start.push(self.rods.len() as u32);
            if let BodyShape::Capsules(c) = &kinds[b.kind as usize].shape {
                rods_of(c, b.orientation, &mut self.rods);
            }
        }
        self.rod_start.push(self.rods.len() as u32);
    }

    /// Forget everything (the plain narrow phase runs).
    pub fn clear(&mut self) {
        self.rods.clear();
        self.rod_start.clear();
        self.rod_pairs.clear();
        self.pair_start.clear();
    }

    /// Body `b`'s rods (after [`RodList::turn`]).
    #[inline(always)]
    pub fn of(&self, b: usize) -> &[Rod] {
        &self.rods[self.rod_start[b] as usize..self.rod_start[b + 1] as usize]
    }

    /// The rod pairs within `margin` of touching for each of `keys`, each pair's `j` seen at
    /// `x_j + shift(n)`; the rods must have been turned to the bodies' orientations. Returns
    /// whether each key is worth keeping: a capsule pair with no rod pair within reach is
    /// not (the other pairs always are).
    pub fn list(
        &mut self,
        kinds: &[GrainKind],
        bodies: &[Body],
        keys: &[PairKey],
        shift: impl Fn(PairKey) -> DVec3,
        margin: f64,
    ) -> Vec<bool> {
        let Self {
            rods,
            rod_start,
            rod_pairs,
            pair_start,
        } = self;
        let of = |b: usize| &rods[rod_start[b] as usize..rod_start[b + 1] as usize];
        rod_pairs.clear();
        pair_start.clear();
        let mut keep = Vec::with_capacity(keys.len());
        for &key in keys {
            pair_start.push(rod_pairs.len() as u32);
            let (i, j) = (key.i as usize, key.j as usize);
            let capsules =
                |b: usize| matches!(kinds[bodies[b].kind as usize].shape, BodyShape::Capsules(_));
            if !(capsules(i) && capsules(j)) {
                keep.push(true);
                continue;
            }
            let xi = bodies[i].position_m;
            let xj = bodies[j].position_m + shift(key);
            let before = rod_pairs.len();
            for (a, ra) in of(i).iter().enumerate() {
                let (p1, q1) = (xi + ra.a, xi + ra.b);
                for (b, rb) in of(j).iter().enumerate() {
                    let (p2, q2) = (xj + rb.a, xj + rb.b);
                    // The rods' distance D_ε, 1-Lipschitz in the points' motion as the
                    // distance is.
                    let (s, t, pull2) = segment_closest(p1, q1, p2, q2);
                    let gap = ((p2.lerp(q2, t) - p1.lerp(q1, s)).length_squared() + pull2).sqrt();
                    // A relative margin keeps the list on the safe side of rounding.
                    if gap < (ra.radius_m + rb.radius_m + margin) * (1.0 + 1e-9) {
                        rod_pairs.push((a as u16, b as u16));
                    }
                }
            }
            keep.push(rod_pairs.len() > before);
        }
        pair_start.push(rod_pairs.len() as u32);
        keep
    }

    /// Drop the entries of the pairs not kept (`keep` as [`RodList::list`] gave it, possibly
    /// with more pairs kept), so the list follows the pairs that remain.
    pub fn retain(&mut self, keep: &[bool]) {
        let (mut pairs, mut start) = (Vec::with_capacity(self.rod_pairs.len()), vec![0u32]);
        for (k, _) in keep.iter().enumerate().filter(|(_, k)| **k) {
            let range = self.pair_start[k] as usize..self.pair_start[k + 1] as usize;
            pairs.extend_from_slice(&self.rod_pairs[range]);
            start.push(pairs.len() as u32);
        }
        self.rod_pairs = pairs;
        self.pair_start = start;
    }

    /// Grain pair `k`'s rod pairs, or `None` when the list is not kept.
    #[inline(always)]
    pub fn pairs_of(&self, k: usize) -> Option<&[(u16, u16)]> {
        let range = self.pair_start.get(k)?..self.pair_start.get(k + 1)?;
        Some(&self.rod_pairs[*range.start as usize..*range.end as usize])
    }
}
