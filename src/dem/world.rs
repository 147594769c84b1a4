//! The DEM world and its time step (DESIGN.md, "The DEM").
//!
//! ```text
//!  step():  kick ½ ── drift ─────────────── [rebuild pairs?] ── forces ── kick ½ ── ledger
//!           v', L_w    x ← (I+L dt) x + (I+L dt/2) v' dt   broad (Rapier)   narrow + law
//!                      H ← (I+L dt) H           wrap, flip cell     Σ f⊗l, energies
//!                      q ← free rotation (DLM)
//! ```
//!
//! Equations of motion (SLLOD, Evans & Morriss): with `v'` the fluctuation about the affine
//! field `L x`, `m dv'/dt = F − m L v'` and `dx/dt = v' + L x`; rotations use the absolute
//! angular velocity and the full body-frame inertia, `dL_w/dt = τ`. The `−m L v'` term is the
//! cell's motion felt by the grains: without it a free grain in a shearing cell would not keep
//! its absolute velocity. The remaining Newtonian term `−m (dL/dt + L²) x` is the macroscopic
//! acceleration of the affine field, which first-order homogenization leaves to the continuum
//! (it is not periodic: it would accelerate a grain and its image differently).
//!
//! Integration is velocity Verlet (kick–drift–kick). Forces at a step use the positions after
//! the drift and, for the dashpot and the tangential spring increments, the half-step
//! velocities that carried the drift, so each tangential increment is exactly the relative
//! displacement of the step. Contact forces are pairwise, so the mean fluctuation momentum
//! stays zero (supplement A.3.1); local damping is not pairwise, and the mean it would create
//! is removed each step, its (tiny) kinetic energy booked as numerical dissipation.
//!
//! The time step is a fraction of `sqrt(m_eff / k_max)`, with `m_eff` the lightest grain's
//! mass (or rotational inertia over squared bounding radius, if smaller) and `k_max` the
//! stiffest contact: the linear stiffness, or the Hertz stiffness at an overlap of 1% of the
//! smallest grain radius, raised if a stiffer contact appears.

use std::collections::HashMap;
use std::time::Instant;

use glam::{DMat3, DVec3, I64Vec3};
use rayon::prelude::*;

use super::body::{Body, BodyShape, GrainKind, renormalized, rotate_free, rotation_by};
use super::broad::{self, PairKey};
use super::cell::{self, PeriodicCell};
use super::contact::geometry::{Placed, touches};
use super::contact::law::{LANES, Lanes, LanesOut};
use super::contact::{ContactModel, Overlap, Touch};
use super::stress::Ledger;
use crate::math::outer;

/// Why a world cannot be built or stepped.
#[derive(Debug, thiserror::Error)]
pub enum DemError {
    #[error(
        "the cell is too small: its smallest height {height_m:e} m must exceed {needed_m:e} m \
         (twice the largest grain extent plus the margin) so a grain meets each neighbour \
         through one image only; use more grains or a lower solid fraction"
    )]
    CellTooSmall { height_m: f64, needed_m: f64 },
    #[error("{0}")]
    Invalid(String),
    #[error(
        "the simulation blew up at step {step} (t = {time_s:e} s): grain {body} has {what}; \
         hint: lower the time-step fraction (now {dt_fraction}) or the contact stiffness"
    )]
    BlowUp {
        step: u64,
        time_s: f64,
        body: usize,
        what: String,
        dt_fraction: f64,
    },
}

/// One contact point's memory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointState {
    pub feature: (u16, u16),
    /// Stored tangential force on j, N.
    pub tangential_n: DVec3,
    /// The overlap as of the last force computation.
    pub overlap: Overlap,
    /// Force on j at the last computation, N.
    pub force_n: DVec3,
}

/// What a contact remembers between steps, in a form that can be saved: grain i, grain j
/// through image n, and per point its sub-shape features and stored tangential force on j (N).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactHistory {
    pub i: u32,
    pub j: u32,
    pub n: [i64; 3],
    pub points: Vec<((u16, u16), DVec3)>,
}

/// A candidate pair with the contact points it currently has.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    pub key: PairKey,
    pub points: Points,
}

/// The contact points of a pair, read as a slice: one inline (a sphere pair never has more,
/// nor do most others), or all on the heap. The sphere force loop reaches its one point
/// without the slice ([`Points::sole`]): through a `SmallVec` it cost 18 instructions more a
/// contact (callgrind).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points {
    /// The only point, when `more` holds none.
    one: Option<PointState>,
    /// Every point, when there are several (then `one` is `None`). The box is a thin
    /// pointer: a pair is 16 bytes shorter than with a bare `Vec` (144 instead of 160; 3%
    /// faster on 10,000 spheres), and it keeps its buffer for the pairs that do have more.
    #[allow(clippy::box_collection)]
    more: Option<Box<Vec<PointState>>>,
}

impl Points {
    fn more_is_empty(&self) -> bool {
        self.more.as_ref().is_none_or(|m| m.is_empty())
    }

    pub fn push(&mut self, p: PointState) {
        if self.one.is_none() && self.more_is_empty() {
            self.one = Some(p);
        } else {
            let more = self.more.get_or_insert_with(Box::default);
            more.extend(self.one.take());
            more.push(p);
        }
    }

    pub fn pop(&mut self) -> Option<PointState> {
        self.more
            .as_mut()
            .and_then(|m| m.pop())
            .or_else(|| self.one.take())
    }

    /// Make these points `points` (the heap's buffer is kept for the next time).
    pub fn set(&mut self, points: &[PointState]) {
        if let Some(m) = &mut self.more {
            m.clear();
        }
        if let [p] = points {
            self.one = Some(*p);
        } else {
            self.one = None;
            if !points.is_empty() {
                self.more
                    .get_or_insert_with(Box::default)
                    .extend_from_slice(points);
            }
        }
    }

    /// The first point, made by `new` if there is none.
    #[inline(always)]
    pub fn sole(&mut self, new: impl FnOnce() -> PointState) -> &mut PointState {
        match &mut self.more {
            Some(m) if !m.is_empty() => &mut m[0],
            _ => self.one.get_or_insert_with(new),
        }
    }
}

impl std::ops::Deref for Points {
    type Target = [PointState];
    fn deref(&self) -> &[PointState] {
        match (&self.one, &self.more) {
            (Some(p), _) => std::slice::from_ref(p),
            (None, Some(m)) => m,
            (None, None) => &[],
        }
    }
}

impl std::ops::DerefMut for Points {
    fn deref_mut(&mut self) -> &mut [PointState] {
        match (&mut self.one, &mut self.more) {
            (Some(p), _) => std::slice::from_mut(p),
            (None, Some(m)) => m,
            (None, None) => &mut [],
        }
    }
}

impl<'a> IntoIterator for &'a Points {
    type Item = &'a PointState;
    type IntoIter = std::slice::Iter<'a, PointState>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<'a> IntoIterator for &'a mut Points {
    type Item = &'a mut PointState;
    type IntoIter = std::slice::IterMut<'a, PointState>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter_mut()
    }
}

impl FromIterator<PointState> for Points {
    fn from_iter<I: IntoIterator<Item = PointState>>(iter: I) -> Self {
        let mut out = Points::default();
        for p in iter {
            out.push(p);
        }
        out
    }
}

/// Wall-clock time per stage, seconds, cumulated.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Timers {
    pub broad_s: f64,
    pub forces_s: f64,
    /// The part of `forces_s` spent in the narrow phase and force laws (the parallel loop).
    pub pairs_s: f64,
    pub integrate_s: f64,
    pub rebuilds: u64,
}

/// Parameters of the integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Integrator {
    /// Time step as a fraction of sqrt(m_eff / k_max).
    pub dt_fraction: f64,
    /// YADE-style local (non-viscous) damping coefficient, 0 = off.
    pub local_damping: f64,
    /// Verlet margin as a fraction of the smallest grain's equivalent radius.
    pub margin_fraction: f64,
}

impl Default for Integrator {
    fn default() -> Self {
        Self {
            dt_fraction: 0.2,
            local_damping: 0.0,
            margin_fraction: 0.2,
        }
    }
}

/// Grains in a periodic cell, their contacts, and the energy ledger.
#[derive(Clone)]
pub struct World {
    pub cell: PeriodicCell,
    pub kinds: Vec<GrainKind>,
    pub bodies: Vec<Body>,
    pub model: ContactModel,
    pub integrator: Integrator,
    /// Time step, s.
    pub dt: f64,
    pub time_s: f64,
    pub step: u64,
    pub ledger: Ledger,
    pub timers: Timers,
    pairs: Vec<Pair>,
    force: Vec<DVec3>,
    torque: Vec<DVec3>,
    /// Σ f ⊗ l over contact points, N m.
    fabric_sum: DMat3,
    /// |Ω| σ : L at the last force computation, W.
    stress_power: f64,
    margin: f64,
    k_max: f64,
    /// Since the last rebuild, per body: how far its surface may have moved.
    moved: Vec<Moved>,
    h_at_rebuild: DMat3,
    stiffness_radius: f64,
    /// Scratch: each body's motion, and the blocked force loop's per-block sums.
    motion: Vec<Motion>,
    blocks: Vec<Block>,
    kind_pairs: Vec<KindPair>,
    /// The serial force loop's scratch, kept between steps.
    scratch: Scratch,
    /// Contact points at the last force computation.
    contact_points: usize,
    /// `motion` does not match the bodies (the drift writes it; a rebuild wraps positions).
    motion_stale: bool,
    /// Per grain kind: 1/m and 1/I, so the per-body loops multiply.
    inverses: Vec<Inverse>,
}

#[derive(Debug, Clone, Copy)]
struct Inverse {
    /// 1/kg.
    mass: f64,
    /// Inverse principal moments, 1/(kg m2).
    inertia: DVec3,
}

/// A body's position and the absolute velocity field of its material, packed for the force
/// loop (one cache line per random access).
#[derive(Debug, Clone, Copy, Default)]
struct Motion {
    /// Centroid, m.
    x: DVec3,
    /// Absolute velocity of the centroid v' + L x, m/s.
    v: DVec3,
    /// Angular velocity, rad/s.
    w: DVec3,
    /// The body's grain kind.
    kind: u32,
}

/// What a pair's force law needs of its two grain kinds, computed once per world:
/// `World::kind_pairs[k_i * kinds + k_j]`.
#[derive(Debug, Clone, Copy)]
struct KindPair {
    /// Square root of the reduced mass m_i m_j / (m_i + m_j), kg^½.
    sqrt_m_eff: f64,
    /// Both kinds are spheres: their radii (m), for the one-point path.
    spheres: Option<(f64, f64)>,
    /// Hertz's effective radius R* of two such spheres, m.
    sphere_r_star: f64,
}

impl KindPair {
    fn table(kinds: &[GrainKind]) -> Vec<KindPair> {
        let mut out = Vec::with_capacity(kinds.len() * kinds.len());
        for ki in kinds {
            for kj in kinds {
                let spheres = match (&ki.shape, &kj.shape) {
                    (BodyShape::Sphere { radius_m: a }, BodyShape::Sphere { radius_m: b }) => {
                        Some((*a, *b))
                    }
                    _ => None,
                };
                out.push(KindPair {
                    sqrt_m_eff: (ki.mass_kg * kj.mass_kg / (ki.mass_kg + kj.mass_kg)).sqrt(),
                    spheres,
                    sphere_r_star: spheres.map_or(0.0, |(a, b)| a * b / (a + b)),
                });
            }
        }
        out
    }
}

/// How far a body's surface may have moved since the pair list was built (the Verlet test):
/// its fluctuation displacement (the affine part is bounded by the cell strain) plus what
/// its rotation can move a surface point, m.
#[derive(Debug, Clone, Copy, Default)]
struct Moved {
    displacement_m: DVec3,
    turned_m: f64,
}

/// What one pair contributes to the sums.
#[derive(Debug, Clone, Copy)]
struct PairOut {
    /// Total force on j (−on i), N; torques on i and j, N m; the image shift H n of j, m
    /// (exactly zero within the cell).
    f: DVec3,
    ti: DVec3,
    tj: DVec3,
    shift: DVec3,
    slip: f64,
    damping: f64,
}

impl World {
    /// A world of `bodies` in `cell`. Bodies must be at rest or moving as they are; their
    /// positions need not be wrapped.
    pub fn new(
        cell: PeriodicCell,
        kinds: Vec<GrainKind>,
        bodies: Vec<Body>,
        model: ContactModel,
        integrator: Integrator,
    ) -> Result<Self, DemError> {
        Self::with_histories(cell, kinds, bodies, model, integrator, Vec::new())
    }

    /// A world as [`World::new`], with the tangential springs of `contacts` (from
    /// [`World::contact_histories`] of an earlier world) carried into its first contacts.
    pub fn with_histories(
        cell: PeriodicCell,
        kinds: Vec<GrainKind>,
        bodies: Vec<Body>,
        model: ContactModel,
        integrator: Integrator,
        contacts: Vec<ContactHistory>,
    ) -> Result<Self, DemError> {
        if kinds.is_empty() || bodies.iter().any(|b| b.kind as usize >= kinds.len()) {
            return Err(DemError::Invalid("every body needs a grain kind".into()));
        }
        if !(model.friction >= 0.0 && model.restitution > 0.0 && model.restitution <= 1.0) {
            return Err(DemError::Invalid(format!(
                "friction must be >= 0 and restitution in (0, 1]: got {} and {}",
                model.friction, model.restitution
            )));
        }
        let r_min = kinds
            .iter()
            .map(|k| k.equivalent_radius_m)
            .fold(f64::INFINITY, f64::min);
        let margin = integrator.margin_fraction * r_min;
        let n = bodies.len();
        let mut w = Self {
            h_at_rebuild: cell.h(),
            cell,
            kinds,
            bodies,
            model,
            integrator,
            dt: 0.0,
            time_s: 0.0,
            step: 0,
            ledger: Ledger::default(),
            timers: Timers::default(),
            pairs: Vec::new(),
            force: vec![DVec3::ZERO; n],
            torque: vec![DVec3::ZERO; n],
            fabric_sum: DMat3::ZERO,
            stress_power: 0.0,
            margin,
            k_max: 0.0,
            moved: vec![Moved::default(); n],
            stiffness_radius: r_min,
            motion: Vec::with_capacity(n),
            blocks: Vec::new(),
            kind_pairs: Vec::new(),
            scratch: Scratch::default(),
            motion_stale: true,
            contact_points: 0,
            inverses: Vec::new(),
        };
        w.kind_pairs = KindPair::table(&w.kinds);
        w.inverses = w
            .kinds
            .iter()
            .map(|k| Inverse {
                mass: 1.0 / k.mass_kg,
                inertia: k.inertia_kgm2.recip(),
            })
            .collect();
        w.check_cell()?;
        w.k_max = w.model.max_stiffness(0.01 * r_min, 0.5 * r_min);
        w.update_dt();
        let n_bodies = w.bodies.len() as u32;
        for c in contacts {
            if c.i >= n_bodies || c.j >= n_bodies || c.points.is_empty() {
                return Err(DemError::Invalid(format!(
                    "a saved contact names grains {} and {} of {n_bodies} or has no points",
                    c.i, c.j
                )));
            }
            let points = c
                .points
                .iter()
                .map(|&(feature, tangential_n)| PointState {
                    feature,
                    tangential_n,
                    // The old normal is not saved: zero makes the first turn a projection.
                    overlap: Overlap {
                        normal: DVec3::ZERO,
                        depth_m: 0.0,
                        radius_m: r_min,
                    },
                    force_n: DVec3::ZERO,
                })
                .collect();
            w.pairs.push(Pair {
                key: PairKey::canonical(c.i, c.j, I64Vec3::from_array(c.n)),
                points,
            });
        }
        w.rebuild();
        w.compute_forces(0.0);
        // (A step sets the power itself at its end, after the kick.)
        w.stress_power = w.cell.volume_m3() * mat_dot(w.stress(), w.cell.velocity_gradient);
        w.ledger.start(w.kinetic_energy(), w.elastic_energy());
        Ok(w)
    }

    fn check_cell(&self) -> Result<(), DemError> {
        let extent = self
            .kinds
            .iter()
            .map(|k| k.bounding_radius_m)
            .fold(0.0, f64::max);
        let needed = 4.0 * extent + 2.0 * self.margin;
        let height = self.cell.heights_m().min_element();
        if height <= needed {
            return Err(DemError::CellTooSmall {
                height_m: height,
                needed_m: needed,
            });
        }
        Ok(())
    }

    fn update_dt(&mut self) {
        let m_eff = self
            .kinds
            .iter()
            .map(|k| {
                k.mass_kg
                    .min(k.inertia_kgm2.min_element() / k.bounding_radius_m.powi(2))
            })
            .fold(f64::INFINITY, f64::min);
        self.dt = self.integrator.dt_fraction * (m_eff / self.k_max).sqrt();
    }

    /// The current contact pairs (candidates with their touching points).
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// The number of touching contact points at the last force computation (the points of
    /// [`World::pairs`], counted by the force loop).
    pub fn contact_points(&self) -> usize {
        self.contact_points
    }

    /// The contacts' memories (features and stored tangential springs), to restore a world
    /// with [`World::with_histories`].
    pub fn contact_histories(&self) -> Vec<ContactHistory> {
        self.pairs
            .iter()
            .filter(|p| !p.points.is_empty())
            .map(|p| ContactHistory {
                i: p.key.i,
                j: p.key.j,
                n: p.key.n.0,
                points: p
                    .points
                    .iter()
                    .map(|q| (q.feature, q.tangential_n))
                    .collect(),
            })
            .collect()
    }

    /// Net contact force (N) and torque (N m) on each body at the last force computation.
    pub fn forces(&self) -> (&[DVec3], &[DVec3]) {
        (&self.force, &self.torque)
    }

    /// Σ over contact points of f ⊗ l (N m): f the force on j, l = x_j + H n − x_i.
    pub fn fabric_sum(&self) -> DMat3 {
        self.fabric_sum
    }

    /// Change the friction of every contact from the next step on, re-capping the stored
    /// tangential springs (the energy released is booked as friction dissipation).
    pub fn set_friction(&mut self, mu: f64) {
        self.model.friction = mu.max(0.0);
        let model = self.model;
        let mut released = 0.0;
        for pair in &mut self.pairs {
            for p in &mut pair.points {
                released += model.recap(&p.overlap, &mut p.tangential_n);
            }
        }
        self.ledger.dissipated_friction_j += released;
    }

    /// Rebuild the pair list: reduce the cell, wrap positions, find candidates, carry over
    /// the contact histories to the new image indices.
    fn rebuild(&mut self) {
        let t0 = Instant::now();
        let basis = self.cell.reduce();
        let mut old: HashMap<PairKey, Points> = HashMap::with_capacity(self.pairs.len());
        let mut wrapped_by = vec![I64Vec3::ZERO; self.bodies.len()];
        for (b, k) in self.bodies.iter_mut().zip(wrapped_by.iter_mut()) {
            let (x, shift) = self.cell.wrap(b.position_m);
            b.position_m = x;
            *k = shift;
        }
        for pair in self.pairs.drain(..) {
            if pair.points.is_empty() {
                continue;
            }
            let mut n = pair.key.n.vec();
            if let Some(m) = &basis {
                n = cell::basis_inverse_apply(m, n);
            }
            // x_i ← x_i − H k_i keeps l = x_j + H n − x_i when n ← n + k_j − k_i.
            let (i, j) = (pair.key.i, pair.key.j);
            n += wrapped_by[j as usize] - wrapped_by[i as usize];
            old.insert(PairKey::canonical(i, j, n), pair.points);
        }
        let centres: Vec<DVec3> = self.bodies.iter().map(|b| b.position_m).collect();
        let extents: Vec<DVec3> = self
            .bodies
            .iter()
            .map(|b| self.kinds[b.kind as usize].half_extents(b.orientation))
            .collect();
        let mut keys = broad::candidate_pairs(&self.cell, &centres, &extents, self.margin);
        // Pairs across the boundary last (the force loop runs them apart).
        keys.sort_by_key(|k| k.n.0 != [0; 3]);
        // Boxes overlap more often than bounding spheres: keep pairs that can touch within
        // the margin (half the candidates of a dense sphere packing).
        keys.retain(|k| {
            let (bi, bj) = (&self.bodies[k.i as usize], &self.bodies[k.j as usize]);
            let reach = self.kinds[bi.kind as usize].bounding_radius_m
                + self.kinds[bj.kind as usize].bounding_radius_m
                + self.margin;
            let l = bj.position_m + self.cell.shift(k.n.vec()) - bi.position_m;
            l.length_squared() < reach * reach
        });
        self.pairs = keys
            .into_iter()
            .map(|key| Pair {
                points: old.remove(&key).unwrap_or_default(),
                key,
            })
            .collect();
        // Histories of pairs the broad phase no longer lists: their springs are released.
        for points in old.values() {
            for p in points {
                self.ledger.dissipated_friction_j += released_energy(&self.model, p);
            }
        }
        self.moved.iter_mut().for_each(|m| *m = Moved::default());
        self.motion_stale = true;
        self.h_at_rebuild = self.cell.h();
        self.timers.rebuilds += 1;
        self.timers.broad_s += t0.elapsed().as_secs_f64();
    }

    fn needs_rebuild(&self) -> bool {
        let strain = (self.cell.h() * self.h_at_rebuild.inverse() - DMat3::IDENTITY)
            .abs()
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(*v));
        let reach = 2.0
            * self
                .kinds
                .iter()
                .map(|k| k.bounding_radius_m)
                .fold(0.0, f64::max)
            + self.margin;
        let (d2, turned) = self.moved.iter().fold((0.0f64, 0.0f64), |(d2, t), m| {
            (d2.max(m.displacement_m.length_squared()), t.max(m.turned_m))
        });
        let worst = d2.sqrt() + turned;
        2.0 * worst + 3.0 * strain * reach >= self.margin
    }

    /// Compute contact forces at the current positions; `dt` is the span of the increments
    /// (0 for a pure evaluation: no spring loading, no dissipation booked).
    ///
    /// Below [`PAIR_BLOCK`] pairs, one serial pass adds each pair to its bodies as it is
    /// done. Above, the pair list is cut into fixed blocks of [`PAIR_BLOCK`] pairs, run in
    /// parallel, each into its own per-body arrays (each pair writes only its own history);
    /// the arrays are then added per body in block order. The blocks depend on the pair count
    /// alone, so the result does not depend on the number of threads. (A gather of per-pair
    /// outputs per body was 5–17% slower on 10,000 spheres, 2 threads: it moved 112 bytes
    /// per candidate pair three times.)
    fn compute_forces(&mut self, dt: f64) {
        let t0 = Instant::now();
        let cell = &self.cell;
        let l = cell.velocity_gradient;
        let kinds = &self.kinds;
        let bodies = &self.bodies;
        let model = &self.model;
        let inverses = &self.inverses;
        let l_map = LinearMap::new(l);
        let motion_of = |b: &Body| {
            motion_of(
                b,
                &kinds[b.kind as usize],
                &inverses[b.kind as usize],
                l_map,
            )
        };
        // Unless the drift wrote it since the last rebuild.
        if self.motion_stale {
            if !parallel(bodies.len(), PARALLEL_BODIES) {
                self.motion.clear();
                self.motion.extend(bodies.iter().map(motion_of));
            } else {
                bodies
                    .par_iter()
                    .with_min_len(1024)
                    .map(motion_of)
                    .collect_into_vec(&mut self.motion);
            }
        }
        self.motion_stale = false;
        let motion = &self.motion;
        let ctx = PairContext {
            h: cell.h(),
            lh: l * cell.h(),
            kinds,
            kind_pairs: &self.kind_pairs,
            n_kinds: self.kinds.len(),
            bodies,
            model,
            motion,
            dt,
        };
        let mut sums = Sums::new(&mut self.force, &mut self.torque);
        sums.force.iter_mut().for_each(|f| *f = DVec3::ZERO);
        sums.torque.iter_mut().for_each(|t| *t = DVec3::ZERO);
        // The rebuild puts the pairs within the cell first.
        let pairs_within = self.pairs.partition_point(|p| p.key.n.0 == [0; 3]);
        let t_pairs = Instant::now();
        if self.pairs.len() < PAIR_BLOCK {
            // Small: one block, no pool hand-offs, each pair added as it is done.
            let mut scratch = std::mem::take(&mut self.scratch);
            self.contact_points =
                ctx.run_forces(&mut scratch, &mut self.pairs, pairs_within, &mut sums);
            self.scratch = scratch;
        } else {
            // Fixed blocks of the pair list, each summed in pair order into its own arrays,
            // then added per body in block order: the same bits on any number of threads
            // (the blocks depend on the pair count alone).
            let n = sums.force.len();
            self.blocks
                .resize_with(self.pairs.len().div_ceil(PAIR_BLOCK), Block::default);
            let parts: Vec<(usize, DMat3, f64, f64)> = self
                .pairs
                .par_chunks_mut(PAIR_BLOCK)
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
                    let within = pairs_within.saturating_sub(b * PAIR_BLOCK);
                    let points = ctx.run_forces(scratch, pairs, within, &mut own);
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
            self.contact_points = 0;
            for (points, fabric, slip, damping) in parts {
                self.contact_points += points;
                sums.fabric += fabric;
                sums.slip += slip;
                sums.damping += damping;
            }
        }
        let fabric = sums.fabric + body_fabric(sums.force, &self.motion);
        self.timers.pairs_s += t_pairs.elapsed().as_secs_f64();
        self.ledger.dissipated_friction_j += sums.slip;
        self.ledger.dissipated_damping_j += sums.damping;
        self.fabric_sum = fabric;
        self.timers.forces_s += t0.elapsed().as_secs_f64();
    }

    /// The homogenized Cauchy stress (tension positive, Pa, not symmetrized):
    /// σ = −(1/|Ω|) [Σ_c f_c ⊗ l_c + Σ_p m_p v'_p ⊗ v'_p].
    pub fn stress(&self) -> DMat3 {
        let (contact, kinetic) = self.stress_parts();
        contact + kinetic
    }

    /// The contact and kinetic parts of the stress, Pa.
    pub fn stress_parts(&self) -> (DMat3, DMat3) {
        self.stress_from(self.kinetic_sum())
    }

    /// Σ_p m_p v'_p ⊗ v'_p, kg m2/s2: in body order within chunks of [`kinetic_chunk`]
    /// bodies, the chunks in order (as the step sums it).
    fn kinetic_sum(&self) -> DMat3 {
        let chunk = |bodies: &[Body]| {
            let mut kin = KineticSum::default();
            for b in bodies {
                kin.add(b, &self.kinds[b.kind as usize]);
            }
            kin.matrix()
        };
        let size = kinetic_chunk(self.bodies.len());
        self.bodies
            .chunks(size)
            .map(chunk)
            .fold(DMat3::ZERO, |a, b| a + b)
    }

    /// The contact and kinetic stress parts, given the kinetic sum.
    fn stress_from(&self, kin: DMat3) -> (DMat3, DMat3) {
        let v = self.cell.volume_m3();
        (self.fabric_sum * (-1.0 / v), kin * (-1.0 / v))
    }

    /// Kinetic energy of the fluctuations and of rotation, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.bodies
            .iter()
            .map(|b| {
                let k = &self.kinds[b.kind as usize];
                let w = b.angular_velocity(k.inertia_kgm2);
                0.5 * k.mass_kg * b.velocity_ms.length_squared() + 0.5 * w.dot(b.angular_momentum)
            })
            .sum()
    }

    /// Kinetic energy (as [`World::kinetic_energy`]) of the grains that touch another: a
    /// rattler flying free in its cage carries no stress, and local damping (proportional to
    /// the force) cannot slow it.
    pub fn kinetic_energy_in_contact(&self) -> f64 {
        let mut touching = vec![false; self.bodies.len()];
        for p in self.pairs.iter().filter(|p| !p.points.is_empty()) {
            touching[p.key.i as usize] = true;
            touching[p.key.j as usize] = true;
        }
        self.bodies
            .iter()
            .zip(touching)
            .filter(|(_, t)| *t)
            .map(|(b, _)| {
                let k = &self.kinds[b.kind as usize];
                let w = b.angular_velocity(k.inertia_kgm2);
                0.5 * k.mass_kg * b.velocity_ms.length_squared() + 0.5 * w.dot(b.angular_momentum)
            })
            .sum()
    }

    /// Elastic energy stored in the contacts, J.
    pub fn elastic_energy(&self) -> f64 {
        self.pairs
            .iter()
            .flat_map(|p| &p.points)
            .map(|p| {
                let (_, _, kt, e_n) = self.model.stiffness(p.overlap.depth_m, p.overlap.radius_m);
                e_n + p.tangential_n.length_squared() / (2.0 * kt)
            })
            .sum()
    }

    /// Unbalanced-force ratio: the mean net contact force on a grain over the mean force of a
    /// contact point (YADE's `unbalancedForce`); 0 in static equilibrium, 0 without contacts.
    pub fn unbalanced_force_ratio(&self) -> f64 {
        let (sum, count) = self
            .pairs
            .iter()
            .flat_map(|p| &p.points)
            .fold((0.0, 0usize), |(s, c), p| (s + p.force_n.length(), c + 1));
        if count == 0 || sum == 0.0 {
            return 0.0;
        }
        let net = self.force.iter().map(|f| f.length()).sum::<f64>() / self.force.len() as f64;
        net / (sum / count as f64)
    }

    /// Momentum of the fluctuations Σ m v', kg m/s.
    pub fn fluctuation_momentum(&self) -> DVec3 {
        self.bodies
            .iter()
            .map(|b| b.velocity_ms * self.kinds[b.kind as usize].mass_kg)
            .sum()
    }

    /// Half kick: v' += (F/m − L v') dt/2, L_w += τ dt/2, with local damping.
    fn kick(&mut self, dt_half: f64) {
        let l = self.cell.velocity_gradient;
        let alpha = self.integrator.local_damping;
        let (kinds, inverses) = (&self.kinds, &self.inverses);
        let (force, torque) = (&self.force, &self.torque);
        let l_map = LinearMap::new(l);
        let local = for_each_body(&mut self.bodies, |idx, b| {
            let k = &kinds[b.kind as usize];
            let mut f = force[idx];
            let mut tq = torque[idx];
            let mut local = 0.0;
            if alpha > 0.0 {
                let w = b.angular_velocity(k.inertia_kgm2);
                let fd = -alpha * f.abs() * b.velocity_ms.signum_or_zero();
                let td = -alpha * tq.abs() * w.signum_or_zero();
                f += fd;
                tq += td;
                // Exact energy the damping takes out in this kick: F · mean velocity · dt/2.
                let v_after = b.velocity_ms + f / k.mass_kg * dt_half - l * b.velocity_ms * dt_half;
                local -= fd.dot(0.5 * (b.velocity_ms + v_after)) * dt_half;
                let lw_after = b.angular_momentum + tq * dt_half;
                let w_after = {
                    let body = b.orientation.inverse() * lw_after;
                    b.orientation * (body / k.inertia_kgm2)
                };
                local -= td.dot(0.5 * (w + w_after)) * dt_half;
            }
            kick_body(b, f, tq, inverses[b.kind as usize].mass, l_map, dt_half);
            local
        });
        self.ledger.dissipated_local_j += local;
        if alpha > 0.0 {
            self.remove_mean_momentum();
        }
    }

    /// Keep Σ m v' = 0 (supplement A.3.1), booking the kinetic energy removed.
    fn remove_mean_momentum(&mut self) {
        let mass: f64 = self
            .bodies
            .iter()
            .map(|b| self.kinds[b.kind as usize].mass_kg)
            .sum();
        let u = self.fluctuation_momentum() / mass;
        // A non-finite mean comes from a grain that blew up: subtracting it would spread
        // the NaN to every grain, and the blow-up check would name the wrong one.
        if u == DVec3::ZERO || !u.is_finite() {
            return;
        }
        for b in &mut self.bodies {
            b.velocity_ms -= u;
        }
        self.ledger.dissipated_numerical_j += 0.5 * mass * u.length_squared();
    }

    /// One time step (module doc).
    ///
    /// Without local damping, the per-body loops are fused: the first half kick with the
    /// drift, and the second with the kinetic stress and the finite check ([`end_of_step`]);
    /// the same arithmetic per body, in the same order, so the same bits, in one pass over the
    /// bodies instead of two or three. (With local damping each kick stays a pass of its own:
    /// the mean momentum is removed after it.) Both run in parallel for many bodies; the
    /// kinetic sum then goes in fixed chunks ([`kinetic_chunk`]), so it does not depend on the
    /// thread count.
    pub fn step(&mut self) -> Result<(), DemError> {
        let dt = self.dt;
        let power_before = self.stress_power;
        let t0 = Instant::now();
        let fused = self.integrator.local_damping == 0.0;
        // Drift.
        let l = self.cell.velocity_gradient;
        let drift = Drift {
            affine: LinearMap::new(DMat3::IDENTITY + l * dt),
            convect: LinearMap::new(DMat3::IDENTITY + l * (0.5 * dt)),
            l: LinearMap::new(l),
            dt,
        };
        let (kinds, inverses) = (&self.kinds, &self.inverses);
        self.motion.resize(self.bodies.len(), Motion::default());
        if fused {
            let (force, torque) = (&self.force, &self.torque);
            let (moved, motion) = (&mut self.moved, &mut self.motion);
            for_each_body_with(&mut self.bodies, moved, motion, |idx, b, moved, motion| {
                let inverse = &inverses[b.kind as usize];
                kick_body(b, force[idx], torque[idx], inverse.mass, drift.l, 0.5 * dt);
                drift.body(b, &kinds[b.kind as usize], inverse, moved, motion);
            });
        } else {
            self.kick(0.5 * dt);
            let (kinds, inverses) = (&self.kinds, &self.inverses);
            let (moved, motion) = (&mut self.moved, &mut self.motion);
            for_each_body_with(&mut self.bodies, moved, motion, |_, b, moved, motion| {
                let k = b.kind as usize;
                drift.body(b, &kinds[k], &inverses[k], moved, motion);
            });
        }
        self.motion_stale = false;
        self.cell.advance(dt);
        self.timers.integrate_s += t0.elapsed().as_secs_f64();
        if self.needs_rebuild() {
            self.rebuild();
        }
        self.compute_forces(dt);
        let t1 = Instant::now();
        let limit2 = self.speed_limit2();
        let (kinetic, blown) = if fused {
            let (inverses, force, torque) = (&self.inverses, &self.force, &self.torque);
            end_of_step(&mut self.bodies, &self.kinds, limit2, |idx, b| {
                let inverse = &inverses[b.kind as usize];
                kick_body(b, force[idx], torque[idx], inverse.mass, drift.l, 0.5 * dt);
            })
        } else {
            self.kick(0.5 * dt);
            end_of_step(&mut self.bodies, &self.kinds, limit2, |_, _| {})
        };
        self.timers.integrate_s += t1.elapsed().as_secs_f64();
        // The kinetic stress changed with the kick: evaluate the power at the step's end.
        let (contact, kinetic) = self.stress_from(kinetic);
        self.stress_power = self.cell.volume_m3() * mat_dot(contact + kinetic, l);
        self.ledger.work_j += 0.5 * (power_before + self.stress_power) * dt;
        self.time_s += dt;
        self.step += 1;
        match blown {
            Some(body) => Err(self.blow_up_error(body)),
            None => Ok(()),
        }
    }

    /// Run `steps` steps.
    pub fn run(&mut self, steps: u64) -> Result<(), DemError> {
        for _ in 0..steps {
            self.step()?;
        }
        Ok(())
    }

    /// Change the imposed velocity gradient (1/s), keeping the stress power consistent.
    pub fn set_velocity_gradient(&mut self, l: DMat3) {
        self.cell.velocity_gradient = l;
        self.stress_power = self.cell.volume_m3() * mat_dot(self.stress(), l);
    }

    /// The square of the speed a grain must not reach, (m/s)²: a thousand times the speed
    /// scale of the stiffest contact.
    fn speed_limit2(&self) -> f64 {
        let speed_limit = 1e3 * (self.k_max / self.kinds[0].mass_kg).sqrt() * self.stiffness_radius;
        speed_limit * speed_limit
    }

    fn blow_up_error(&self, body: usize) -> DemError {
        let limit2 = self.speed_limit2();
        DemError::BlowUp {
            step: self.step,
            time_s: self.time_s,
            body,
            what: blow_up(&self.bodies[body], limit2).unwrap_or_default(),
            dt_fraction: self.integrator.dt_fraction,
        }
    }

    /// Re-derive the time step if a contact got stiffer than the one it was chosen for.
    pub fn refresh_time_step(&mut self) {
        let k = self
            .pairs
            .iter()
            .flat_map(|p| &p.points)
            .map(|p| {
                self.model
                    .max_stiffness(p.overlap.depth_m, p.overlap.radius_m)
            })
            .fold(self.k_max, f64::max);
        if k > self.k_max {
            self.k_max = k;
            self.update_dt();
        }
    }
}

/// What the per-pair force computation reads.
struct PairContext<'a> {
    /// The lattice H (columns are the cell vectors) and L H, the velocity of its vectors.
    h: DMat3,
    lh: DMat3,
    kinds: &'a [GrainKind],
    kind_pairs: &'a [KindPair],
    n_kinds: usize,
    bodies: &'a [Body],
    model: &'a ContactModel,
    motion: &'a [Motion],
    dt: f64,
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

    #[inline(always)]
    fn add(&mut self, key: &PairKey, o: &PairOut) {
        let (i, j) = (key.i as usize, key.j as usize);
        self.force[i] -= o.f;
        self.torque[i] += o.ti;
        self.force[j] += o.f;
        self.torque[j] += o.tj;
        self.fabric = o.add_image_fabric(self.fabric);
        self.slip += o.slip;
        self.damping += o.damping;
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
    found: Vec<Touch>,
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

impl PairContext<'_> {
    /// Narrow phase and force laws for a run of pairs, each pair's result added to `sums`
    /// (at most once per pair). Returns the number of contact points.
    ///
    /// Sphere pairs: the geometry (which touch, normal, overlap, relative velocity at the
    /// contact point) goes straight into the [`LANES`] of the force law; each full set of lanes
    /// is run and handed out at once ([`PairContext::run_lanes`]), while its pairs are still in
    /// the first-level cache. (One scalar pass doing geometry and force law per pair was 1.12x
    /// slower: its body was longer than the processor's reorder window. Two passes over the
    /// run, geometry into a per-pair buffer then the lanes, were 1.03x slower on 1,000 spheres
    /// (8 rounds, paired) and the same on 10,000; strips of 64-512 pairs through those two
    /// passes, and the square roots in a vector pass of their own, were slower still.) Pairs
    /// of other shapes go to [`PairContext::shaped_pair`], after the spheres.
    ///
    /// The first `within` pairs are within the cell, the rest across its boundary: each part
    /// has a loop of its own ([`PairContext::sphere_pairs`]), with no image arithmetic or
    /// branch in the first (together 6% fewer instructions a step on 1,000 spheres).
    fn run_forces(
        &self,
        scratch: &mut Scratch,
        pairs: &mut [Pair],
        within: usize,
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
        for &k in &shaped {
            let k = k as usize;
            let mut out = PairOut::default();
            self.shaped_pair(scratch, &mut pairs[k], &mut out);
            sums.add(&pairs[k].key, &out);
            points += pairs[k].points.len();
        }
        scratch.shaped = shaped;
        points
    }

    /// The sphere pairs of a run (module doc of [`PairContext::run_forces`]), all within the
    /// cell or all `ACROSS` its boundary (so neither loop branches on the image); the other
    /// pairs' indices (plus `offset`) go to `shaped`. `kind_pair` gives the [`KindPair`] of
    /// two grains. Returns the contact points.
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
            let xi = mi.x;
            let d = xj - xi;
            let reach = ri + rj;
            let dist2 = d.length_squared();
            if dist2 >= reach * reach {
                if let Some(p) = pair.points.pop() {
                    let out = PairOut {
                        slip: released_energy(model, &p),
                        ..PairOut::default()
                    };
                    sums.add(&pair.key, &out);
                }
                continue;
            }
            let dist = dist2.sqrt();
            let normal = if dist > 0.0 {
                d * dist.recip()
            } else {
                DVec3::Z
            };
            let overlap = reach - dist;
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
            let (f, slip, damping) = if done.exact[l] {
                p.tangential_n = done.tangential(l);
                (done.force(l), done.slip[l], done.damping[l])
            } else {
                // The normal turned too far for the vector branch: the scalar law.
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
            // Both torques are along n × f (one cross product for the two grains).
            let nf = p.overlap.normal.cross(f);
            // Sums::add's sums, with the torques' minus signs folded into subtractions
            // (through a shared helper taking −a n × f they cost 4.5 instructions a contact).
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

    /// The force of a pair that is not two spheres: every touching pair of sub-shapes, each
    /// point with its own history.
    fn shaped_pair(&self, scratch: &mut Scratch, pair: &mut Pair, out: &mut PairOut) {
        let PairContext {
            h,
            lh,
            kinds,
            kind_pairs,
            n_kinds,
            bodies,
            model,
            motion,
            dt,
        } = *self;
        let (i, j) = (pair.key.i as usize, pair.key.j as usize);
        let (mi, mj) = (&motion[i], &motion[j]);
        let kp = kind_pairs[mi.kind as usize * n_kinds + mj.kind as usize];
        let (xj, vj0) = image_of(mj, pair.key, h, lh);
        let xi = mi.x;
        out.shift = xj - mj.x;
        let apply = |t: &Touch, n_old: DVec3, ft: &mut DVec3, out: &mut PairOut| -> DVec3 {
            let vi = mi.v + mi.w.cross(t.point - xi);
            let vj = vj0 + mj.w.cross(t.point - xj);
            let pf = model.force(&t.overlap(), n_old, vj - vi, kp.sqrt_m_eff, dt, ft);
            let f = pf.force_n;
            out.f += f;
            out.tj += (t.point - xj).cross(f);
            out.ti -= (t.point - xi).cross(f);
            out.slip += pf.slip_j;
            out.damping += pf.damping_j;
            f
        };
        let (ki, kj) = (&kinds[mi.kind as usize], &kinds[mj.kind as usize]);
        let Scratch { found, next, .. } = scratch;
        found.clear();
        let reach = ki.bounding_radius_m + kj.bounding_radius_m;
        if (xj - xi).length_squared() < reach * reach {
            touches(place(ki, &bodies[i], xi), place(kj, &bodies[j], xj), found);
        }
        next.clear();
        for t in found.iter() {
            let (mut ft, n_old) = pair
                .points
                .iter()
                .find(|p| p.feature == t.feature)
                .map_or((DVec3::ZERO, t.normal), |p| {
                    (p.tangential_n, p.overlap.normal)
                });
            let f = apply(t, n_old, &mut ft, out);
            next.push(PointState {
                feature: t.feature,
                tangential_n: ft,
                overlap: t.overlap(),
                force_n: f,
            });
        }
        // Points that stopped touching release their tangential springs.
        for p in &pair.points {
            if !next.iter().any(|q| q.feature == p.feature) {
                out.slip += released_energy(model, p);
            }
        }
        pair.points.set(next);
    }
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
fn released_energy(model: &ContactModel, p: &PointState) -> f64 {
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

impl PairOut {
    /// `m` plus this pair's part of the fabric that is not summed over bodies
    /// ([`body_fabric`] takes the part within the cell): f ⊗ H n, skipped within the cell.
    #[inline(always)]
    fn add_image_fabric(&self, m: DMat3) -> DMat3 {
        if self.shift == DVec3::ZERO {
            m
        } else {
            m + outer(self.f, self.shift)
        }
    }
}

impl Default for PairOut {
    // Not derived: glam's `DMat3::default()` is the identity.
    fn default() -> Self {
        Self {
            f: DVec3::ZERO,
            ti: DVec3::ZERO,
            tj: DVec3::ZERO,
            shift: DVec3::ZERO,
            slip: 0.0,
            damping: 0.0,
        }
    }
}

/// Below this many bodies a fork–join of the pool costs more than the work it shares (measured:
/// 1000 spheres run slower on 2 threads than on 1 when every loop forks).
const PARALLEL_BODIES: usize = 4_096;
/// Pairs per block of the blocked force loop, and the pair count from which it is used.
const PAIR_BLOCK: usize = 8_192;
/// Bodies per chunk of the kinetic stress sum: one chunk below [`PARALLEL_BODIES`] (the
/// plain sum in body order), else fixed chunks, summed in parallel when there are threads,
/// in an order that does not depend on their number.
fn kinetic_chunk(n: usize) -> usize {
    if n < PARALLEL_BODIES { n.max(1) } else { 1024 }
}

/// Bodies per task of the per-body reduction.
const BODY_CHUNK: usize = 2_048;

/// Whether a loop over `n` items is worth the pool.
fn parallel(n: usize, threshold: usize) -> bool {
    n >= threshold && rayon::current_num_threads() > 1
}

/// Bodies at once: parallel chunks when the pool has more than one thread. Returns the sum
/// of what `f` returns (in a thread-count-dependent order when parallel).
fn for_each_body(bodies: &mut [Body], f: impl Fn(usize, &mut Body) -> f64 + Sync) -> f64 {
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

/// Like [`for_each_body`], each body with its own slots of `a` and `b`.
fn for_each_body_with<A: Send, B: Send>(
    bodies: &mut [Body],
    a: &mut [A],
    b: &mut [B],
    f: impl Fn(usize, &mut Body, &mut A, &mut B) + Sync,
) {
    if !parallel(bodies.len(), PARALLEL_BODIES) {
        for (i, ((body, a), b)) in bodies.iter_mut().zip(a).zip(b).enumerate() {
            f(i, body, a, b);
        }
    } else {
        bodies
            .par_iter_mut()
            .zip(a.par_iter_mut())
            .zip(b.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .for_each(|(i, ((body, a), b))| f(i, body, a, b));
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

/// The end of a step over the bodies, in chunks of [`kinetic_chunk`] (in parallel for many
/// bodies): `kick` each body (given its index), then add it to the kinetic sum Σ m v' ⊗ v'
/// (summed as [`World::kinetic_sum`] sums it) and find the first that blew up ([`blow_up`]).
fn end_of_step(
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
fn kick_body(b: &mut Body, f: DVec3, tq: DVec3, inv_mass: f64, l: LinearMap, dt_half: f64) {
    b.velocity_ms += (f * inv_mass - l.apply(b.velocity_ms)) * dt_half;
    b.angular_momentum += tq * dt_half;
}

/// A sum of m v' ⊗ v' over bodies, kept as its six distinct entries: the same bits as the
/// full matrices' sum (v_a v_b m and v_b v_a m are the same number), in two thirds of the
/// arithmetic.
#[derive(Clone, Copy, Default)]
struct KineticSum([f64; 6]);

impl KineticSum {
    /// Add one body's m v' ⊗ v'.
    #[inline(always)]
    fn add(&mut self, b: &Body, k: &GrainKind) {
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

    fn matrix(self) -> DMat3 {
        let [xx, xy, xz, yy, yz, zz] = self.0;
        DMat3::from_cols_array(&[xx, xy, xz, xy, yy, yz, xz, yz, zz])
    }
}

/// Whether [`blow_up`] may find something wrong with a body: true whenever it does (a
/// non-finite velocity makes |v|² NaN or infinite, and a sum is finite only if every term
/// is), in a third of its instructions (its six finiteness tests were 35 of a sphere's 144
/// at the end of a step).
#[inline(always)]
fn may_have_blown(b: &Body, limit2: f64) -> bool {
    let (x, v2) = (b.position_m, b.velocity_ms.length_squared());
    v2 > limit2 || v2.is_nan() || !(x.x + x.y + x.z).is_finite()
}

/// What is wrong with a body that blew up: a non-finite state, or a speed whose square is
/// over `limit2`; `None` if nothing.
#[inline(always)]
fn blow_up(b: &Body, limit2: f64) -> Option<String> {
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
struct Drift {
    affine: LinearMap,
    convect: LinearMap,
    l: LinearMap,
    dt: f64,
}

impl Drift {
    #[inline(always)]
    fn body(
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
/// velocity at the start, rad/s. Out of line: inlined, it cost the per-body loop of spheres
/// 13 instructions a body (callgrind).
#[inline(never)]
fn turn_free(b: &mut Body, k: &GrainKind, dt: f64) -> DVec3 {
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
struct LinearMap {
    m: DMat3,
    diagonal: Option<DVec3>,
}

impl LinearMap {
    fn new(m: DMat3) -> Self {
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
    fn apply(&self, v: DVec3) -> DVec3 {
        match self.diagonal {
            Some(d) => d * v,
            None => self.m * v,
        }
    }
}

/// A body's [`Motion`] in the velocity gradient `l`.
#[inline(always)]
fn motion_of(b: &Body, k: &GrainKind, inverse: &Inverse, l: LinearMap) -> Motion {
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

/// The double contraction A : B.
pub fn mat_dot(a: DMat3, b: DMat3) -> f64 {
    a.x_axis.dot(b.x_axis) + a.y_axis.dot(b.y_axis) + a.z_axis.dot(b.z_axis)
}

trait SignumOrZero {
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

    /// [`Points`] hold one point inline or several on the heap, and read back what they
    /// were given either way.
    #[test]
    fn points_read_as_the_slice_they_were_given() {
        let point = |k: u16| PointState {
            feature: (k, 0),
            tangential_n: DVec3::splat(k as f64),
            overlap: Overlap {
                normal: DVec3::Z,
                depth_m: 1e-6,
                radius_m: 1e-3,
            },
            force_n: DVec3::ZERO,
        };
        let features = |p: &Points| p.iter().map(|q| q.feature.0).collect::<Vec<_>>();
        let mut p = Points::default();
        assert!(p.is_empty());
        p.sole(|| point(7)).tangential_n = DVec3::X;
        assert_eq!(features(&p), [7]);
        assert_eq!(p[0].tangential_n, DVec3::X);
        // An existing point is the sole one: `new` is not called.
        assert_eq!(p.sole(|| unreachable!()).feature.0, 7);
        p.push(point(8));
        p.push(point(9));
        assert_eq!(features(&p), [7, 8, 9]);
        assert_eq!(p.sole(|| unreachable!()).feature.0, 7);
        assert_eq!(p.pop().map(|q| q.feature.0), Some(9));
        p.set(&[point(1)]);
        assert_eq!(features(&p), [1]);
        p.set(&[point(2), point(3)]);
        assert_eq!(features(&p), [2, 3]);
        p.set(&[]);
        assert!(p.is_empty() && p.pop().is_none());
        let q: Points = [point(4), point(5)].into_iter().collect();
        assert_eq!(features(&q), [4, 5]);
        assert_eq!(q.len(), 2);
    }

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
