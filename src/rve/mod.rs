//! The RVE lab: controlled loading of periodic packings (DESIGN.md stage 2; supplement A, D).
//!
//! [`control`] servo-controls any of the six deformation-rate components to a target stress;
//! [`protocol`] runs loading paths with it. (Packing preparation, yield detection and sweeps
//! join here.)

pub mod control;
pub mod protocol;
pub mod yield_point;

pub use control::{Drive, MixedControl};
pub use protocol::Triaxial;
