//! From measurements to a material card (DESIGN.md stage 3; supplement E and F).
//!
//! [`yield_surface`] defines and fits the Mohr–Coulomb, Drucker–Prager and nonlinear
//! Mohr–Coulomb "F" surfaces to yield points, with bootstrap intervals and fit quality;
//! [`elasticity`] turns elastic.csv into monotone modulus tables and power laws;
//! [`material`] is the card the MPM reads; [`plots`] draws the fits as PNGs.

pub mod elasticity;
pub mod material;
pub mod plots;
pub mod yield_surface;

pub use material::MaterialCard;
pub use yield_surface::{Fit, FitError, Model, Principal, Surface};
