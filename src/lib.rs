//! sandhom: numerical homogenization of sand from grain-level simulations.
//!
//! The stages of DESIGN.md, each a module that depends only on the stages before it:
//! [`grain`] (shapes and exact mass properties) is the first; the periodic DEM, the RVE lab,
//! the fit, the MPM solver and the viewers follow.

pub mod analysis;
pub mod dem;
pub mod export;
pub mod fit;
pub mod grain;
pub mod math;
pub mod mpm;
pub mod output;
pub mod rve;
pub mod scene;
#[cfg(feature = "viewer")]
pub mod viewer;
pub mod viz;
