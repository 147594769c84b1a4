//! Contacts, split as in YADE: [`geometry`] says what touches (overlap, normal, point),
//! [`law`] how force follows from it and its history. Adding a shape never touches a law.

pub mod geometry;
pub mod law;
pub mod physics;
pub mod rod_lanes;

pub use geometry::{Overlap, Touch};
pub use law::{ContactModel, Law, PointForce};
