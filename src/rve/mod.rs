//! The RVE lab: controlled loading of periodic packings (docs/DESIGN.md stage 2; supplement A, D).
//!
//! [`prepare`] compacts packings to a quasi-static state and [`packing`] saves and reuses
//! them; [`control`] servo-controls any of the six deformation-rate components to a target
//! stress; [`protocol`] runs loading paths with it (and shear probes); [`yield_point`] finds
//! peak, critical and dissipation yield points of a test; [`lab`] runs one test start to end
//! and writes its folder; [`sweep`] runs a grid of them, resumable; [`records`] are the rows of
//! a sweep's yield_points.csv and elastic.csv and what they are made from, which the fit reads
//! back.

pub mod control;
pub mod lab;
pub mod packing;
pub mod prepare;
pub mod protocol;
pub mod records;
pub mod stationarity;
pub mod sweep;
pub mod yield_point;

pub use control::{Drive, MixedControl};
pub use protocol::{LoadPath, Probes, Sample, Test, TestRecord};
