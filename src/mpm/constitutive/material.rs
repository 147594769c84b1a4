//! A material ready for the solver (docs/DESIGN.md, "The MPM"): the card's density,
//! elasticity, yield surface and dilatancy angle, with what every particle's update would
//! otherwise work out again (the trigonometry, [`Angles`]; the lane kernel's constants,
//! `mpm::fast::constitutive`).

use super::hencky::Elastic;
use super::principal::Angles;
use crate::material::{MaterialCard, Surface};
use crate::mpm::fast::constitutive::Kernel;

/// A material ready for the solver. Built by [`Material::new`], which also works out the
/// trigonometry the yield check and the return mapping would otherwise redo per particle
/// ([`Angles`]); the fields are read-only so that it cannot go stale.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    density_kgm3: f64,
    elastic: Elastic,
    surface: Surface,
    dilatancy_angle_deg: f64,
    angles: Angles,
    /// The eight-lane update, if it applies to this material (`mpm::fast::constitutive`).
    pub(super) kernel: Option<Kernel>,
}

impl Material {
    pub fn new(
        density_kgm3: f64,
        elastic: Elastic,
        surface: Surface,
        dilatancy_angle_deg: f64,
    ) -> Self {
        let angles = Angles::of(&surface, dilatancy_angle_deg);
        Self {
            density_kgm3,
            kernel: Kernel::of(&elastic, &surface, &angles),
            elastic,
            angles,
            surface,
            dilatancy_angle_deg,
        }
    }

    /// From a checked card.
    pub fn from_card(card: &MaterialCard) -> Self {
        Self::new(
            card.density_kgm3,
            Elastic::from_card(&card.elasticity),
            card.yield_surface
                .surface()
                .expect("a checked card has its surface"),
            card.dilatancy_angle_deg,
        )
    }

    pub fn density_kgm3(&self) -> f64 {
        self.density_kgm3
    }
    pub fn elastic(&self) -> &Elastic {
        &self.elastic
    }
    pub fn surface(&self) -> &Surface {
        &self.surface
    }
    /// The trigonometry worked out once ([`Angles`]).
    pub(crate) fn angles(&self) -> &Angles {
        &self.angles
    }
    pub fn dilatancy_angle_deg(&self) -> f64 {
        self.dilatancy_angle_deg
    }

    /// The P-wave speed sqrt((B + 4/3 μ)/ρ) at the stiffest moduli, m/s.
    pub fn wave_speed_ms(&self) -> f64 {
        let (b, m) = self.elastic.max_moduli();
        ((b + 4.0 / 3.0 * m) / self.density_kgm3).sqrt()
    }
}
