//! sandhom: numerical homogenization of sand from grain-level simulations.
//!
//! The stages of docs/DESIGN.md, each a module that depends only on the stages before it:
//! [`grain`] (shapes and exact mass properties) → [`dem`] (grains in a periodic deforming
//! cell) → [`rve`] (the lab: packings, loading paths, yield points) → [`fit`] (surfaces and
//! elasticity fitted to a sweep) → [`material`] (what a card is) ← [`mpm`] (the continuum
//! solver that runs a card), with [`math`] under all of them; [`scene`], [`viz`], [`export`],
//! [`analysis`] and the viewer read from all of them; [`input`] and [`output`] (what every
//! input file is checked for, how every output is written) sit under all of them.

pub mod analysis;
pub mod dem;
pub mod export;
pub mod fit;
pub mod grain;
pub mod input;
pub mod material;
pub mod math;
pub mod mpm;
pub mod output;
pub mod rve;
pub mod scene;
#[cfg(feature = "viewer")]
pub mod viewer;
pub mod viz;
