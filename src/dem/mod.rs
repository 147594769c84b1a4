//! Grain dynamics in a triply periodic deforming cell (docs/DESIGN.md stage 2's engine; supplement
//! A and D).
//!
//! The pipeline of one [`World::step`], each stage in its own module:
//!
//! | stage | module | does |
//! |---|---|---|
//! | boundary | [`cell`] | lattice H, velocity gradient L, wrapping, images, Lees–Edwards flips |
//! | broad phase | [`broad`] | Rapier's BVH over grains and their ghost images -> pairs (i, j, n) |
//! | narrow phase | [`contact::geometry`] | touching sub-shapes: point, normal, overlap |
//! | rod lists | `rods` | capsule grains' rods per step, the Verlet list of rod pairs |
//! | pair constants | [`contact::physics`] | per pair of grain kinds: reduced mass, R* of two spheres |
//! | force law | [`contact::law`] | linear or Hertz–Mindlin, dashpot from restitution, Coulomb spring |
//! | force loop | `forces` | every pair through geometry and law, summed per grain (blocked, parallel) |
//! | contact memory | [`pairs`] | pairs (i, j, n), their points' features and tangential springs |
//! | integration | `integrate`, [`body`] | SLLOD velocity Verlet, exact free rotation (DLM) |
//! | measurement | [`stress`] | homogenized stress, coordination, solid fraction, energies |
//! | energy ledger | [`ledger`] | work on the cell against stored and dissipated energy |
//! | sanity | [`sanity`] | the bounds a state must keep to be physics (solid fraction, overlaps, ledger) |
//!
//! [`world`] holds the grains and runs the step through these stages.

pub mod body;
pub mod broad;
pub mod cell;
pub mod contact;
mod forces;
mod integrate;
pub mod ledger;
pub mod pack;
pub mod pairs;
mod rods;
pub mod sanity;
pub mod stress;
pub mod world;

/// The revision of the grains' physics (contact geometry, laws, integration): raised when a
/// change moves the result of the same settings, and written into every packing's provenance
/// and every sweep test's identity, so no cached packing or finished test made before it is
/// reused after it. 2: nearly parallel rods' contact point is continuous in their angle.
/// 3: that point comes from the rods' closest points pulled towards their middles, so the
/// rod contact is a potential's gradient again ([`contact::geometry::ROD_MIDDLE_PULL`]).
pub const PHYSICS_REVISION: u32 = 3;

pub use body::{Body, BodyShape, GrainKind};
pub use cell::PeriodicCell;
pub use contact::{ContactModel, Law};
pub use ledger::Ledger;
pub use pairs::ContactHistory;
pub use stress::{Measurement, invariants};
pub use world::{DemError, Integrator, World};
