//! From measurements to a material card (docs/DESIGN.md stage 3; supplement E and F).
//!
//! [`yield_surface`] fits the Mohr–Coulomb, Drucker–Prager and nonlinear Mohr–Coulomb "F"
//! surfaces of [`crate::material::surface`] to yield points, with bootstrap intervals and fit
//! quality; [`elasticity`] turns elastic.csv into monotone modulus tables and power laws;
//! [`plots`] draws the fits as PNGs. The card it writes is [`crate::material::MaterialCard`].

pub mod elasticity;
pub mod plots;
pub mod yield_surface;

pub use yield_surface::{Fit, FitError, Model};
