//! What a material card is (docs/DESIGN.md stage 3 → 4): the versioned TOML card
//! ([`MaterialCard`]), the yield surfaces it names with their functions and gradients
//! ([`surface`]), and its elasticity curves ([`elasticity`]). `fit` writes cards; `mpm`
//! reads them; neither of those imports the other.

pub mod card;
pub mod elasticity;
pub mod surface;

pub use card::{
    CardError, DruckerPragerCard, Elasticity, Estimate, FitReport, MaterialCard, ModelFit,
    MohrCoulombCard, NestedChoice, NonlinearMcCard, Provenance, Quality, SCHEMA_VERSION,
    YieldTable,
};
pub use elasticity::{Curve, PowerLaw};
pub use surface::{Principal, Surface, mohr_coulomb, mohr_coulomb_planes};
