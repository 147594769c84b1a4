//! The RVE lab: controlled loading of periodic packings (docs/DESIGN.md stage 2; supplement A, D).
//!
//! [`prepare`] makes quasi-static packings and saves them; [`control`] servo-controls any of
//! the six deformation-rate components to a target stress; [`protocol`] runs loading paths
//! with it (and shear probes); [`yield_point`] finds peak, critical and dissipation yield
//! points of a test; [`records`] are the rows of a sweep's yield_points.csv and elastic.csv
//! and what they are made from, which the fit reads back.

pub mod control;
pub mod prepare;
pub mod protocol;
pub mod records;
pub mod yield_point;

pub use control::{Drive, MixedControl};
pub use protocol::{LoadPath, Probes, Sample, Test, TestRecord};
