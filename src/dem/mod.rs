//! Grain dynamics in a triply periodic deforming cell (DESIGN.md stage 2's engine; supplement
//! A and D).
//!
//! The pipeline of one [`World::step`], each stage in its own module:
//!
//! | stage | module | does |
//! |---|---|---|
//! | boundary | [`cell`] | lattice H, velocity gradient L, wrapping, images, Lees–Edwards flips |
//! | broad phase | [`broad`] | Rapier's BVH over grains and their ghost images -> pairs (i, j, n) |
//! | narrow phase | [`contact::geometry`] | touching sub-shapes: point, normal, overlap |
//! | force law | [`contact::law`] | linear or Hertz–Mindlin, dashpot from restitution, Coulomb spring |
//! | integration | [`world`], [`body`] | SLLOD velocity Verlet, exact free rotation (DLM) |
//! | measurement | [`stress`] | homogenized stress, coordination, solid fraction, energy ledger |
//!
//! [`Boundary`] is the seam for walls: today the only boundary is the periodic cell.

pub mod body;
pub mod broad;
pub mod cell;
pub mod contact;
pub mod pack;
pub mod stress;
pub mod world;

pub use body::{Body, BodyShape, GrainKind};
pub use cell::PeriodicCell;
pub use contact::{ContactModel, Law};
pub use stress::{Ledger, Measurement, invariants};
pub use world::{ContactHistory, DemError, Integrator, World};

/// What bounds the grains. Walls given as signed distance fields (planes, boxes, cylinders,
/// moving and rotating) join this enum with the drum and slope scenes.
#[derive(Debug, Clone, PartialEq)]
pub enum Boundary {
    Periodic(PeriodicCell),
}
