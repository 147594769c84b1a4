//! The contact force loop: for every candidate pair, the narrow phase
//! ([`super::contact::geometry`]) and the force law ([`super::contact::law`]), each pair's
//! force and torques added to its two grains, its part of the fabric Σ f ⊗ l and the energy
//! its contact dissipated to the sums.
//!
//! Sphere pairs go through the law's vector lanes; so do the contact points of capsule grains
//! whose rod pairs are listed (`dem::rods`), after their touches were found four rod pairs at
//! a time (`contact::rod_lanes`); other shapes go one pair at a time, by the scalar law, each
//! point added to the sums as the lanes add theirs (so the plain narrow phase of capsules
//! gives the fast one's bits). Below
//! a block's worth of pairs ([`block_len`]: [`PAIR_BLOCK`] sphere pairs, fewer pairs of
//! capsule grains) one serial pass adds each pair to its bodies as it is done; above, the
//! pair list is cut into fixed blocks run in parallel, each into its own per-body arrays, then
//! added per body in block order: the blocks depend on the pair lists alone, so the result
//! does not depend on the number of threads.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::body::{Body, BodyShape, GrainKind};
use super::broad::PairKey;
use super::contact::geometry::{Placed, sphere_overlap, touches};
use super::contact::law::{LANES, Lanes, LanesOut};
use super::contact::physics::KindPair;
use super::contact::rod_lanes::{RodBatch, rod_touches};
use super::contact::{ContactModel, Overlap, Touch};
use super::integrate::{Motion, PARALLEL_BODIES, parallel};
use super::pairs::{Pair, PointState};
use super::rods::RodList;
use crate::math::outer;

/// Pairs per block of the blocked force loop, and the pair count from which it is used, for
/// sphere pairs; [`block_len`] scales it down for capsule grains.
const PAIR_BLOCK: usize = 8_192;
/// The work of one listed rod pair in sphere pairs (1,000 hexapods against 1,000 spheres:
/// about 105 ns a rod pair in the force loop against 23 ns a sphere pair).
const ROD_PAIR_WEIGHT: usize = 4;
/// The shortest block, so the per-block arrays and their reduction stay small beside it.
const MIN_BLOCK: usize = 1_024;
/// Bodies per task of the per-body reduction.
const BODY_CHUNK: usize = 2_048;

/// What the per-pair force computation reads.
pub(super) struct PairContext<'a> {
    /// The lattice H (columns are the cell vectors) and L H, the velocity of its vectors.
    pub h: DMat3,
    pub lh: DMat3,
    pub kinds: &'a [GrainKind],
    /// [`KindPair::table`] of `kinds`.
    pub kind_pairs: &'a [KindPair],
    pub n_kinds: usize,
    pub bodies: &'a [Body],
    pub model: &'a ContactModel,
    pub motion: &'a [Motion],
    pub dt: f64,
    /// Capsule grains' rods this step and the rod pairs of each pair (empty: the plain
    /// narrow phase).
    pub rods: &'a RodList,
}

/// The per-body and global sums the pairs feed.
struct Sums<'a> {
    force: &'a mut [DVec3],
    torque: &'a mut [DVec3],
    fabric: DMat3,
    slip: f64,
    damping: f64,
}

impl<'a> Sums<'a> {
    fn new(force: &'a mut [DVec3], torque: &'a mut [DVec3]) -> Self {
        Self {
            force,
            torque,
            fabric: DMat3::ZERO,
            slip: 0.0,
            damping: 0.0,
        }
    }

    /// One contact point's force `f` on j (−f on i) at `ri` from i's centre and `rj` from
    /// j's image's, with the image shift of a pair across the boundary, and the energy it
    /// dissipated.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn add_point(
        &mut self,
        i: u32,
        j: u32,
        ri: DVec3,
        rj: DVec3,
        shift: Option<DVec3>,
        f: DVec3,
        slip: f64,
        damping: f64,
    ) {
        let (i, j) = (i as usize, j as usize);
        self.force[i] -= f;
        self.torque[i] -= ri.cross(f);
        self.force[j] += f;
        self.torque[j] += rj.cross(f);
        if let Some(shift) = shift {
            self.fabric += outer(f, shift);
        }
        self.slip += slip;
        self.damping += damping;
    }
}

/// One block of the blocked force loop: its own per-body sums and scratch.
#[derive(Default, Clone)]
struct Block {
    force: Vec<DVec3>,
    torque: Vec<DVec3>,
    scratch: Scratch,
}

/// Per-thread scratch space of the force computation.
#[derive(Default, Clone)]
struct Scratch {
    /// The old normals of a pair's points, beside `next`.
    n_old: Vec<DVec3>,
    found: Vec<Touch>,
    /// The capsules' narrow phase: its lanes, and the touches of a run's listed pairs, each
    /// with the pair's place in the run.
    rod_batch: Box<RodBatch>,
    rod_found: Vec<(u32, Touch)>,
    next: Vec<PointState>,
    /// Indices into the run of the pairs of other shapes.
    shaped: Vec<u32>,
}

/// A touching sphere pair in the lanes, waiting for its force: its contact point's memory,
/// and what the sums, the torques and the fabric need of it.
struct Waiting<'p> {
    point: &'p mut PointState,
    /// The two grains.
    i: u32,
    j: u32,
    /// Distances of the contact point from the two centres, m.
    ai: f64,
    aj: f64,
    /// The image shift H n (m) of a pair across the boundary.
    shift: Option<DVec3>,
}

/// A touching point of capsule grains in the lanes, waiting for its force: its memory, and
/// what the sums, the torques and the fabric need of it.
struct PointWaiting<'p> {
    point: &'p mut PointState,
    i: u32,
    j: u32,
    /// The contact point from the centres of i and of j's image, m.
    ri: DVec3,
    rj: DVec3,
    /// The image shift H n (m) of a pair across the boundary.
    shift: Option<DVec3>,
}

/// A pair of grains as its contact points see them: grain i, j's image (its centre `xj` and
/// the velocity of its material there, `vj`), the image shift of a pair across the boundary
/// and the law's √m_eff of their kinds.
struct Frame<'a> {
    mi: &'a Motion,
    mj: &'a Motion,
    xj: DVec3,
    vj: DVec3,
    shift: Option<DVec3>,
    sqrt_m_eff: f64,
}

impl Frame<'_> {
    /// A contact point `c`'s lever arms from i's centre and from j's image's, and the
    /// velocity of j's material there relative to i's.
    #[inline(always)]
    fn at(&self, c: DVec3) -> (DVec3, DVec3, DVec3) {
        let (ri, rj) = (c - self.mi.x, c - self.xj);
        let v_rel = (self.vj + self.mj.w.cross(rj)) - (self.mi.v + self.mi.w.cross(ri));
        (ri, rj, v_rel)
    }
}

impl PairContext<'_> {
    /// Narrow phase and force laws for a run of pairs, each pair's result added to `sums`
    /// (at most once per pair). Returns the number of contact points.
    ///
    /// Sphere pairs: the geometry (which touch, normal, overlap, relative velocity at the
    /// contact point) goes straight into the [`LANES`] of the force law; each full set of lanes
    /// is run and handed out at once ([`PairContext::run_lanes`]), while its pairs are still in
    /// the first-level cache (the alternatives measured are in docs/perf.md, "DEM"). Pairs
    /// of other shapes go to [`PairContext::shaped_pair`], after the spheres.
    ///
    /// The first `within` pairs are within the cell, the rest across its boundary: each part
    /// has a loop of its own ([`PairContext::sphere_pairs`]), with no image arithmetic or
    /// branch in the first. `base` is the index of the run's first pair in the world's list.
    fn run_forces(
        &self,
        scratch: &mut Scratch,
        pairs: &mut [Pair],
        within: usize,
        base: usize,
        sums: &mut Sums,
    ) -> usize {
        scratch.shaped.clear();
        let (within, across) = pairs.split_at_mut(within.min(pairs.len()));
        let shaped = &mut scratch.shaped;
        let mut points = 0;
        if let [kp] = self.kind_pairs {
            // One grain kind: what the law needs of the pair's kinds is the same for all.
            let kp = |_: &Motion, _: &Motion| *kp;
            points += self.sphere_pairs::<false>(within, 0, shaped, sums, kp);
            points += self.sphere_pairs::<true>(across, within.len(), shaped, sums, kp);
        } else {
            let (table, n) = (self.kind_pairs, self.n_kinds);
            let kp = |mi: &Motion, mj: &Motion| table[mi.kind as usize * n + mj.kind as usize];
            points += self.sphere_pairs::<false>(within, 0, shaped, sums, kp);
            points += self.sphere_pairs::<true>(across, within.len(), shaped, sums, kp);
        }
        let shaped = std::mem::take(&mut scratch.shaped);
        // The touches of the pairs whose rods are listed, all at once: their rod pairs fill
        // the lanes across grain pairs (`contact::rod_lanes`).
        let mut listed = std::mem::take(&mut scratch.rod_found);
        listed.clear();
        for &k in &shaped {
            let pair = &pairs[k as usize];
            if let Some(list) = self.rod_list(pair, base + k as usize) {
                let (i, j) = (pair.key.i as usize, pair.key.j as usize);
                let xi = self.motion[i].x;
                let (xj, _) = image_of(&self.motion[j], pair.key, self.h, self.lh);
                let (ri, rj) = (self.rods.of(i), self.rods.of(j));
                rod_touches(xi, ri, xj, rj, list, k, &mut scratch.rod_batch, &mut listed);
            }
        }
        scratch.rod_batch.flush(&mut listed);
        // Then each pair in order: its points' histories, and their forces through the law's
        // lanes (the others' at once, by the scalar law, [`PairContext::pair_forces`]).
        let (mut lanes, mut done) = (Lanes::idle(), LanesOut::zeroed());
        let mut waiting: [Option<PointWaiting>; LANES] = std::array::from_fn(|_| None);
        let mut count = 0;
        let mut cursor = 0;
        let mut run = pairs.iter_mut().enumerate();
        let Scratch {
            found: plain_found,
            next,
            n_old,
            ..
        } = scratch;
        for &k in &shaped {
            let Some((_, pair)) = run.find(|(index, _)| *index == k as usize) else {
                break;
            };
            if self.rod_list(pair, base + k as usize).is_none() {
                self.plain_touches(pair, plain_found);
                self.pair_forces(next, n_old, pair, plain_found.iter(), sums);
                points += pair.points.len();
                continue;
            }
            let start = cursor;
            while cursor < listed.len() && listed[cursor].0 == k {
                cursor += 1;
            }
            let found = &listed[start..cursor];
            self.carry_histories(next, n_old, pair, found.iter().map(|(_, t)| t), sums);
            let frame = self.frame(pair.key);
            points += pair.points.len();
            for ((point, (_, t)), &n_old) in pair.points.iter_mut().zip(found).zip(n_old.iter()) {
                let (ri, rj, v_rel) = frame.at(t.point);
                lanes.set(
                    count,
                    t.normal,
                    n_old,
                    v_rel,
                    point.tangential_n,
                    t.overlap_m,
                    t.radius_m,
                    frame.sqrt_m_eff,
                );
                waiting[count] = Some(PointWaiting {
                    point,
                    i: pair.key.i,
                    j: pair.key.j,
                    ri,
                    rj,
                    shift: frame.shift,
                });
                count += 1;
                if count == LANES {
                    self.run_point_lanes(&lanes, &mut done, &mut waiting, sums);
                    count = 0;
                }
            }
        }
        if count > 0 {
            lanes.idle_from(count);
            self.run_point_lanes(&lanes, &mut done, &mut waiting[..count], sums);
        }
        scratch.rod_found = listed;
        scratch.shaped = shaped;
        points
    }

    /// The force law on a set of lanes of touching points of capsule grains, each point's
    /// result stored in its history and added to `sums` as [`PairContext::pair_forces`] adds
    /// it (the same sums in the same order, so the same bits).
    #[inline(always)]
    fn run_point_lanes(
        &self,
        lanes: &Lanes,
        done: &mut LanesOut,
        waiting: &mut [Option<PointWaiting>],
        sums: &mut Sums,
    ) {
        let (model, dt) = (self.model, self.dt);
        model.force_lanes(dt, lanes, done);
        for (l, w) in waiting.iter_mut().enumerate() {
            // Always set by the caller (an entry is overwritten before it is read again).
            let Some(w) = w.as_mut() else { continue };
            let (f, slip, damping) = lane_result(model, dt, lanes, done, l, w.point);
            sums.add_point(w.i, w.j, w.ri, w.rj, w.shift, f, slip, damping);
        }
    }

    /// What every contact point of pair `key` needs of its two grains ([`Frame`]).
    #[inline(always)]
    fn frame(&self, key: PairKey) -> Frame<'_> {
        let (mi, mj) = (&self.motion[key.i as usize], &self.motion[key.j as usize]);
        let (xj, vj) = image_of(mj, key, self.h, self.lh);
        Frame {
            mi,
            mj,
            xj,
            vj,
            shift: (key.n.0 != [0; 3]).then(|| xj - mj.x),
            sqrt_m_eff: self.kind_pairs[mi.kind as usize * self.n_kinds + mj.kind as usize]
                .sqrt_m_eff,
        }
    }

    /// The listed rod pairs of capsule pair `pair`, the world's pair `index`, if there is a
    /// list (`dem::rods`).
    #[inline(always)]
    fn rod_list(&self, pair: &Pair, index: usize) -> Option<&[(u16, u16)]> {
        let kind = |b: u32| &self.kinds[self.motion[b as usize].kind as usize].shape;
        match (kind(pair.key.i), kind(pair.key.j)) {
            (BodyShape::Capsules(_), BodyShape::Capsules(_)) => self.rods.pairs_of(index),
            _ => None,
        }
    }

    /// The touches of a pair by the plain narrow phase ([`touches`]), into `found` (cleared).
    fn plain_touches(&self, pair: &Pair, found: &mut Vec<Touch>) {
        let (i, j) = (pair.key.i as usize, pair.key.j as usize);
        let (mi, mj) = (&self.motion[i], &self.motion[j]);
        let (xj, _) = image_of(mj, pair.key, self.h, self.lh);
        let xi = mi.x;
        let (ki, kj) = (&self.kinds[mi.kind as usize], &self.kinds[mj.kind as usize]);
        found.clear();
        let reach = ki.bounding_radius_m + kj.bounding_radius_m;
        if (xj - xi).length_squared() < reach * reach {
            touches(
                place(ki, &self.bodies[i], xi),
                place(kj, &self.bodies[j], xj),
                found,
            );
        }
    }

    /// The sphere pairs of a run (module doc of [`PairContext::run_forces`]), all within the
    /// cell or all `ACROSS` its boundary (so neither loop branches on the image); the other
    /// pairs' indices (plus `offset`) go to `shaped`. `kind_pair` gives the [`KindPair`] of
    /// two grains. The touch is the geometry's ([`sphere_overlap`]), the pair's constants
    /// the [`KindPair`]'s, the force the law's lanes ([`ContactModel::force_lanes`]): only
    /// the loop is this path's own (tested against the general path,
    /// `the_sphere_loop_is_the_general_contact_path`). Returns the contact points.
    #[inline(always)]
    fn sphere_pairs<const ACROSS: bool>(
        &self,
        pairs: &mut [Pair],
        offset: usize,
        shaped: &mut Vec<u32>,
        sums: &mut Sums,
        kind_pair: impl Fn(&Motion, &Motion) -> KindPair,
    ) -> usize {
        let PairContext {
            h,
            lh,
            model,
            motion,
            ..
        } = *self;
        let (mut lanes, mut done) = (Lanes::idle(), LanesOut::zeroed());
        let mut waiting: [Option<Waiting>; LANES] = std::array::from_fn(|_| None);
        let (mut count, mut points) = (0, 0);
        for (k, pair) in pairs.iter_mut().enumerate() {
            let (mi, mj) = (&motion[pair.key.i as usize], &motion[pair.key.j as usize]);
            let kp = kind_pair(mi, mj);
            let Some((ri, rj)) = kp.spheres else {
                shaped.push((offset + k) as u32);
                continue;
            };
            let (xj, vj0) = if ACROSS {
                image_of(mj, pair.key, h, lh)
            } else {
                (mj.x, mj.v)
            };
            let Some((normal, overlap)) = sphere_overlap(xj - mi.x, ri + rj) else {
                if let Some(p) = pair.points.pop() {
                    sums.slip += released_energy(model, &p);
                }
                continue;
            };
            // The contact point sits a_i = r_i − δ/2 from x_i along n and a_j from x_j against
            // it, so the rotations enter the relative velocity as −(a_i ω_i + a_j ω_j) × n.
            let (ai, aj) = (ri - 0.5 * overlap, rj - 0.5 * overlap);
            let t = Overlap {
                normal,
                depth_m: overlap,
                radius_m: kp.sphere_r_star,
            };
            let Pair { key, points: pts } = pair;
            let point = pts.sole(|| PointState {
                feature: (0, 0),
                tangential_n: DVec3::ZERO,
                overlap: t,
                force_n: DVec3::ZERO,
            });
            let (n_old, ft) = (point.overlap.normal, point.tangential_n);
            point.overlap = t;
            let v_rel = vj0 - mi.v - (mi.w * ai + mj.w * aj).cross(normal);
            lanes.set(
                count,
                normal,
                n_old,
                v_rel,
                ft,
                overlap,
                kp.sphere_r_star,
                kp.sqrt_m_eff,
            );
            waiting[count] = Some(Waiting {
                point,
                i: key.i,
                j: key.j,
                ai,
                aj,
                shift: ACROSS.then(|| xj - mj.x),
            });
            count += 1;
            if count == LANES {
                points += self.run_lanes(&lanes, &mut done, &mut waiting, sums);
                count = 0;
            }
        }
        if count > 0 {
            lanes.idle_from(count);
            points += self.run_lanes(&lanes, &mut done, &mut waiting[..count], sums);
        }
        points
    }

    /// The force law on a set of lanes of touching sphere pairs (vector instructions), each
    /// pair's result stored in its history and added to `sums`. Returns the pairs done.
    #[inline(always)]
    fn run_lanes(
        &self,
        lanes: &Lanes,
        done: &mut LanesOut,
        waiting: &mut [Option<Waiting>],
        sums: &mut Sums,
    ) -> usize {
        let (model, dt) = (self.model, self.dt);
        model.force_lanes(dt, lanes, done);
        for (l, w) in waiting.iter_mut().enumerate() {
            // Always set by the caller (an entry is overwritten before it is read again).
            let Some(w) = w.as_mut() else { continue };
            let p = &mut *w.point;
            let (f, slip, damping) = lane_result(model, dt, lanes, done, l, p);
            // Both torques are along n × f (one cross product for the two grains).
            let nf = p.overlap.normal.cross(f);
            // Sums::add_point's sums, with the torques along n × f.
            let (i, j) = (w.i as usize, w.j as usize);
            sums.force[i] -= f;
            sums.torque[i] -= w.ai * nf;
            sums.force[j] += f;
            sums.torque[j] -= w.aj * nf;
            if let Some(shift) = w.shift {
                sums.fabric += outer(f, shift);
            }
            sums.slip += slip;
            sums.damping += damping;
        }
        waiting.len()
    }

    /// The force of a pair that is not two spheres from its touches `found` (every touching
    /// pair of sub-shapes), each point with its own history, by the scalar law, each point
    /// added to `sums` as it is done; `next` and `n_old` are scratch.
    fn pair_forces<'t>(
        &self,
        next: &mut Vec<PointState>,
        n_old: &mut Vec<DVec3>,
        pair: &mut Pair,
        found: impl Iterator<Item = &'t Touch> + Clone,
        sums: &mut Sums,
    ) {
        let (model, dt) = (self.model, self.dt);
        self.carry_histories(next, n_old, pair, found.clone(), sums);
        let frame = self.frame(pair.key);
        for ((p, t), &n_old) in pair.points.iter_mut().zip(found).zip(n_old.iter()) {
            let (ri, rj, v_rel) = frame.at(t.point);
            let pf = model.force(
                &p.overlap,
                n_old,
                v_rel,
                frame.sqrt_m_eff,
                dt,
                &mut p.tangential_n,
            );
            p.force_n = pf.force_n;
            sums.add_point(
                pair.key.i,
                pair.key.j,
                ri,
                rj,
                frame.shift,
                pf.force_n,
                pf.slip_j,
                pf.damping_j,
            );
        }
    }

    /// Make a pair's points its touches `found`, each with the tangential spring of the point
    /// of the same features if it had one (else none), and its old normal in `n_old` (the
    /// touch's own for a new point); points that stopped touching release their springs into
    /// `sums`. The forces are left to the caller; `next` is scratch.
    fn carry_histories<'t>(
        &self,
        next: &mut Vec<PointState>,
        n_old: &mut Vec<DVec3>,
        pair: &mut Pair,
        found: impl Iterator<Item = &'t Touch>,
        sums: &mut Sums,
    ) {
        next.clear();
        n_old.clear();
        for t in found {
            let (ft, normal) = pair
                .points
                .iter()
                .find(|p| p.feature == t.feature)
                .map_or((DVec3::ZERO, t.normal), |p| {
                    (p.tangential_n, p.overlap.normal)
                });
            next.push(PointState {
                feature: t.feature,
                tangential_n: ft,
                overlap: t.overlap(),
                force_n: DVec3::ZERO,
            });
            n_old.push(normal);
        }
        for p in &pair.points {
            if !next.iter().any(|q| q.feature == p.feature) {
                sums.slip += released_energy(self.model, p);
            }
        }
        pair.points.set(next);
    }
}

/// Lane `l`'s force on j, slip and dashpot energy, stored in its point `p` (its tangential
/// spring and force): the vector branch's where it is exact, else the scalar law's (the
/// normal turned too far for the vector branch).
#[inline(always)]
fn lane_result(
    model: &ContactModel,
    dt: f64,
    lanes: &Lanes,
    done: &LanesOut,
    l: usize,
    p: &mut PointState,
) -> (DVec3, f64, f64) {
    let (f, slip, damping) = if done.exact[l] {
        p.tangential_n = done.tangential(l);
        (done.force(l), done.slip[l], done.damping[l])
    } else {
        let pf = model.force(
            &p.overlap,
            lanes.n_old(l),
            lanes.v(l),
            lanes.sqrt_m[l],
            dt,
            &mut p.tangential_n,
        );
        (pf.force_n, pf.slip_j, pf.damping_j)
    };
    p.force_n = f;
    (f, slip, damping)
}

/// The pairs per block of the blocked force loop for `pairs` grain pairs holding `rod_pairs`
/// listed rod pairs: [`PAIR_BLOCK`] pairs' worth of work, each rod pair weighing
/// [`ROD_PAIR_WEIGHT`] sphere pairs, at least [`MIN_BLOCK`]. It depends on the lists alone,
/// not on the threads, so neither does the result.
fn block_len(pairs: usize, rod_pairs: usize) -> usize {
    if rod_pairs == 0 {
        return PAIR_BLOCK;
    }
    (PAIR_BLOCK * pairs / (pairs + ROD_PAIR_WEIGHT * rod_pairs)).clamp(MIN_BLOCK, PAIR_BLOCK)
}

/// Where grain j's image `n` of a pair is and how its material moves there: `x_j + H n` and
/// `v_j + L H n` (the affine field at the image's own place). Pairs within the cell come
/// first in the list, so this branch is taken in one run.
#[inline(always)]
fn image_of(mj: &Motion, key: PairKey, h: DMat3, lh: DMat3) -> (DVec3, DVec3) {
    if key.n.0 == [0; 3] {
        (mj.x, mj.v)
    } else {
        let n = key.n.vec().as_dvec3();
        (mj.x + h * n, mj.v + lh * n)
    }
}

/// The energy of a contact point's tangential spring, released when the point opens.
pub(super) fn released_energy(model: &ContactModel, p: &PointState) -> f64 {
    let (_, _, kt, _) = model.stiffness(p.overlap.depth_m, p.overlap.radius_m);
    p.tangential_n.length_squared() / (2.0 * kt)
}

fn place<'a>(k: &'a GrainKind, b: &Body, x: DVec3) -> Placed<'a> {
    Placed {
        shape: &k.shape,
        position: x,
        orientation: b.orientation,
        curvature_radius_m: k.equivalent_radius_m,
    }
}

/// Σ_b F_b ⊗ x_b over the net contact forces: with Σ_c f_c ⊗ H n_c over the pairs, this is
/// the fabric Σ_c f_c ⊗ l_c (each pair adds f ⊗ x_j to j and −f ⊗ x_i to i), summed over the
/// bodies rather than the (three times more) contacts. In fixed chunks, so the result does not
/// depend on the number of threads.
fn body_fabric(force: &[DVec3], motion: &[Motion]) -> DMat3 {
    let chunk = |(f, m): (&[DVec3], &[Motion])| {
        f.iter()
            .zip(m)
            .fold(DMat3::ZERO, |s, (f, m)| s + outer(*f, m.x))
    };
    const CHUNK: usize = 4096;
    if !parallel(force.len(), PARALLEL_BODIES) {
        force
            .chunks(CHUNK)
            .zip(motion.chunks(CHUNK))
            .map(chunk)
            .fold(DMat3::ZERO, |a, b| a + b)
    } else {
        let parts: Vec<DMat3> = force
            .par_chunks(CHUNK)
            .zip(motion.par_chunks(CHUNK))
            .map(chunk)
            .collect();
        parts.into_iter().fold(DMat3::ZERO, |a, b| a + b)
    }
}

/// What the pair loop gives the world for a step: the touching points, the fabric
/// Σ_c f_c ⊗ l_c (N m), and the energy dissipated by slip and by the dashpots (J).
pub(super) struct Totals {
    pub points: usize,
    pub fabric: DMat3,
    pub slip: f64,
    pub damping: f64,
}

/// The force loop's scratch, kept between steps: the serial loop's, and each block's
/// per-body arrays.
#[derive(Default, Clone)]
pub(super) struct ForceLoop {
    blocks: Vec<Block>,
    scratch: Scratch,
}

impl ForceLoop {
    /// Every pair's force added to `force` and `torque` (zero on entry), per body (module
    /// doc). The pairs within the cell come first in `pairs` (the rebuild puts them there).
    pub(super) fn run(
        &mut self,
        ctx: &PairContext,
        pairs: &mut [Pair],
        force: &mut [DVec3],
        torque: &mut [DVec3],
    ) -> Totals {
        let mut sums = Sums::new(force, torque);
        let pairs_within = pairs.partition_point(|p| p.key.n.0 == [0; 3]);
        let mut points = 0;
        let per_block = block_len(pairs.len(), ctx.rods.rod_pairs.len());
        if pairs.len() < per_block {
            // Small: one block, no pool hand-offs, each pair added as it is done.
            points = ctx.run_forces(&mut self.scratch, pairs, pairs_within, 0, &mut sums);
        } else {
            // Fixed blocks of the pair list, each summed in pair order into its own arrays,
            // then added per body in block order: the same bits on any number of threads
            // (the blocks depend on the pair lists alone).
            let n = sums.force.len();
            self.blocks
                .resize_with(pairs.len().div_ceil(per_block), Block::default);
            let parts: Vec<(usize, DMat3, f64, f64)> = pairs
                .par_chunks_mut(per_block)
                .zip(self.blocks.par_iter_mut())
                .enumerate()
                .map(|(b, (pairs, block))| {
                    let Block {
                        force,
                        torque,
                        scratch,
                    } = block;
                    // Zero from the reduction below, which clears what it reads (one pass
                    // over the block's arrays, not two): only a new block needs filling.
                    if force.len() != n {
                        force.clear();
                        force.resize(n, DVec3::ZERO);
                        torque.clear();
                        torque.resize(n, DVec3::ZERO);
                    }
                    let mut own = Sums::new(force, torque);
                    let within = pairs_within.saturating_sub(b * per_block);
                    let points = ctx.run_forces(scratch, pairs, within, b * per_block, &mut own);
                    (points, own.fabric, own.slip, own.damping)
                })
                .collect();
            // Each block's arrays as chunks of BODY_CHUNK bodies: chunk c of every block goes
            // to the task that sums body chunk c.
            let mut by_chunk: Vec<Vec<(&mut [DVec3], &mut [DVec3])>> =
                (0..n.div_ceil(BODY_CHUNK)).map(|_| Vec::new()).collect();
            for b in &mut self.blocks {
                let parts = b
                    .force
                    .chunks_mut(BODY_CHUNK)
                    .zip(b.torque.chunks_mut(BODY_CHUNK));
                for (c, part) in parts.enumerate() {
                    by_chunk[c].push(part);
                }
            }
            sums.force
                .par_chunks_mut(BODY_CHUNK)
                .zip(sums.torque.par_chunks_mut(BODY_CHUNK))
                .zip(by_chunk.par_iter_mut())
                .for_each(|((f, t), blocks)| {
                    for (bf, bt) in blocks.iter_mut() {
                        for (f, bf) in f.iter_mut().zip(bf.iter_mut()) {
                            *f += *bf;
                            *bf = DVec3::ZERO;
                        }
                        for (t, bt) in t.iter_mut().zip(bt.iter_mut()) {
                            *t += *bt;
                            *bt = DVec3::ZERO;
                        }
                    }
                });
            for (p, fabric, slip, damping) in parts {
                points += p;
                sums.fabric += fabric;
                sums.slip += slip;
                sums.damping += damping;
            }
        }
        Totals {
            points,
            fabric: sums.fabric + body_fabric(sums.force, ctx.motion),
            slip: sums.slip,
            damping: sums.damping,
        }
    }
}
