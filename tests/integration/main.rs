//! The integration tests, one binary (each file is a module): every test binary links the
//! whole Rerun stack, about 275 MB with line tables, so thirteen of them filled the disk of a
//! CI machine and took most of its link time.

mod common;

mod assets;
mod bad_inputs;
mod cli_dem;
mod cli_mass;
mod cli_mpm;
mod cli_sweep;
mod dem_physics;
mod fit;
mod fuzz_inputs;
mod grains;
mod mpm_constitutive;
mod mpm_physics;
mod mpm_reference;
mod rve;
mod scenes;
mod viewer;
