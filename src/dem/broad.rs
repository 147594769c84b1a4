//! The broad phase: which grains may touch, across the periodic boundary.
//!
//! Rapier's BVH broad phase (`BroadPhaseBvh`) does the search, as the user's design card
//! asks; this module is the periodic wrapper around it. Every grain gets an axis-aligned box
//! (its extent at its current orientation, grown by half the Verlet margin, so pairs closer
//! than the margin are found). A grain that lies within reach of a cell face also gets
//! *ghost* boxes at its images `x + H n`, `n ∈ {-1, 0, 1}³`: along each axis k an image across
//! the far face when it is near the near face (`s_k h_k < reach`) and vice versa, where `h_k`
//! is the cell height across face k and the reach is the largest grain extent plus the margin.
//! The broad phase then reports overlapping boxes; ghost–ghost pairs are dropped (each has an
//! original–ghost twin), and every pair is mapped back once to `(i, j, n)` with `i < j`
//! (for a grain near its own image, `i == j` and the lexicographically positive `n`).
//!
//! The list is a Verlet list: `World` rebuilds it only when grains have moved, turned or been
//! strained far enough to use up the margin.

use std::collections::HashSet;

use glam::{DVec3, I64Vec3};
use rapier3d_f64::dynamics::{IntegrationParameters, RigidBodySet};
use rapier3d_f64::geometry::{
    ActiveCollisionTypes, BroadPhaseBvh, BroadPhasePairEvent, ColliderBuilder, ColliderSet,
};

use super::cell::PeriodicCell;

/// A candidate pair: grain `i`, grain `j` seen through image `n` (at `x_j + H n`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PairKey {
    pub i: u32,
    pub j: u32,
    pub n: I64Vec3Key,
}

/// `I64Vec3` with the traits a key needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct I64Vec3Key(pub [i64; 3]);

impl I64Vec3Key {
    pub fn vec(self) -> I64Vec3 {
        I64Vec3::from_array(self.0)
    }
}

impl PairKey {
    /// The canonical key of the contact between `a` and the image `n` of `b`.
    pub fn canonical(a: u32, b: u32, n: I64Vec3) -> Self {
        let flip = a > b || (a == b && n.to_array() < (-n).to_array());
        if flip {
            Self {
                i: b,
                j: a,
                n: I64Vec3Key((-n).to_array()),
            }
        } else {
            Self {
                i: a,
                j: b,
                n: I64Vec3Key(n.to_array()),
            }
        }
    }
}

/// One box handed to the broad phase.
struct Leaf {
    body: u32,
    image: I64Vec3,
}

/// Candidate pairs for grains at `centres` (wrapped into the cell) with world half extents
/// `half_extents`, found by Rapier's broad phase. `margin` is the Verlet skin, m.
pub fn candidate_pairs(
    cell: &PeriodicCell,
    centres: &[DVec3],
    half_extents: &[DVec3],
    margin: f64,
) -> Vec<PairKey> {
    let heights = cell.heights_m();
    let max_extent = half_extents.iter().fold(0.0f64, |m, e| m.max(e.length()));
    let mut colliders = ColliderSet::new();
    let mut leaves: Vec<Leaf> = Vec::with_capacity(centres.len() * 2);
    let mut add =
        |colliders: &mut ColliderSet, body: u32, image: I64Vec3, centre: DVec3, half: DVec3| {
            let c = ColliderBuilder::cuboid(half.x, half.y, half.z)
                .translation(centre)
                .active_collision_types(ActiveCollisionTypes::all())
                .build();
            let handle = colliders.insert(c);
            let index = handle.into_raw_parts().0 as usize;
            if leaves.len() <= index {
                leaves.resize_with(index + 1, || Leaf {
                    body: u32::MAX,
                    image: I64Vec3::ZERO,
                });
            }
            leaves[index] = Leaf { body, image };
        };
    for (b, (&x, &e)) in centres.iter().zip(half_extents).enumerate() {
        let half = e + DVec3::splat(0.5 * margin);
        add(&mut colliders, b as u32, I64Vec3::ZERO, x, half);
        // Images within reach of the cell (module doc).
        let reach = e.length() + max_extent + margin;
        let s = cell.reduced(x);
        let options: [Vec<i64>; 3] = std::array::from_fn(|k| {
            let mut o = vec![0];
            if s[k] * heights[k] < reach {
                o.push(1);
            }
            if (1.0 - s[k]) * heights[k] < reach {
                o.push(-1);
            }
            o
        });
        for &nx in &options[0] {
            for &ny in &options[1] {
                for &nz in &options[2] {
                    let n = I64Vec3::new(nx, ny, nz);
                    if n != I64Vec3::ZERO {
                        add(&mut colliders, b as u32, n, x + cell.shift(n), half);
                    }
                }
            }
        }
    }
    let params = IntegrationParameters {
        normalized_prediction_distance: 0.0,
        ..IntegrationParameters::default()
    };
    let bodies = RigidBodySet::new();
    let handles: Vec<_> = colliders.iter().map(|(h, _)| h).collect();
    let mut broad = BroadPhaseBvh::new();
    let mut events = Vec::new();
    broad.update(&params, &colliders, &bodies, &handles, &[], &mut events);
    let mut pairs = HashSet::with_capacity(events.len());
    for event in events {
        let BroadPhasePairEvent::AddPair(p) = event else {
            continue;
        };
        let a = &leaves[p.collider1.into_raw_parts().0 as usize];
        let b = &leaves[p.collider2.into_raw_parts().0 as usize];
        let (ghost_a, ghost_b) = (a.image != I64Vec3::ZERO, b.image != I64Vec3::ZERO);
        if ghost_a && ghost_b {
            continue;
        }
        // Contact between a and b at relative image b.image - a.image.
        let n = b.image - a.image;
        if a.body == b.body && n == I64Vec3::ZERO {
            continue;
        }
        pairs.insert(PairKey::canonical(a.body, b.body, n));
    }
    let mut pairs: Vec<PairKey> = pairs.into_iter().collect();
    pairs.sort_unstable();
    pairs
}
