//! Packing preparation (docs/DESIGN.md stage 2): servo-controlled isotropic compaction to a
//! quasi-static state.
//!
//! Compaction starts from a seeded random insertion ([`crate::dem::pack::random_loose`]) and
//! drives the three normal stresses to `−p0` with the [`MixedControl`] servo (shear strain
//! rates held at zero), with a chosen friction (0 gives the densest packing; the test friction
//! gives a loose one) and local damping. It ends only when the packing is **quasi-static**,
//! checked every `check_every_steps` steps, all of:
//! - every normal stress within `axis_tolerance` (default 1%) of `p0`;
//! - the unbalanced-force ratio (mean net force on a grain / mean contact force) below
//!   `max_unbalanced` (default 1e-2);
//! - kinetic / elastic energy below `max_kinetic_over_elastic` (default 1e-4), the kinetic
//!   energy being that of the grains in contact: a rattler spinning or flying in its cage
//!   carries no stress, and local damping (proportional to force) cannot slow it, so it would
//!   hold the ratio up forever (the report gives the ratio with rattlers too).
//!
//! [`super::packing`] saves the result and reuses it.

use glam::DMat3;
use serde::{Deserialize, Serialize};

use super::control::MixedControl;
use crate::dem::{DemError, World};

/// When a packing counts as quasi-static (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuasiStatic {
    pub axis_tolerance: f64,
    pub max_unbalanced: f64,
    pub max_kinetic_over_elastic: f64,
    pub check_every_steps: u64,
}

impl Default for QuasiStatic {
    fn default() -> Self {
        Self {
            axis_tolerance: 0.01,
            max_unbalanced: 1e-2,
            max_kinetic_over_elastic: 1e-4,
            check_every_steps: 200,
        }
    }
}

/// How to compact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compaction {
    /// Target pressure p0, Pa (compression positive).
    pub pressure_pa: f64,
    /// Largest strain rate of the servo, 1/s; capped further at half the strain per step the
    /// grains can follow ([`crate::dem::sanity::MAX_STRAIN_PER_STEP`]), which for large grains
    /// (long time steps) is the lower.
    pub max_rate_per_s: f64,
    /// Servo response time, in time steps.
    pub response_steps: f64,
    pub criteria: QuasiStatic,
    /// Give up after this many steps.
    pub max_steps: u64,
}

/// The state a preparation ended in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrepReport {
    pub steps: u64,
    /// The three normal stresses, compression positive, Pa.
    pub normal_stress_pa: [f64; 3],
    pub unbalanced_force_ratio: f64,
    /// Kinetic energy of the grains in contact over the elastic energy.
    pub kinetic_over_elastic: f64,
    /// The same with every grain's kinetic energy.
    pub total_kinetic_over_elastic: f64,
    pub solid_fraction: f64,
    pub coordination: f64,
    pub criteria: QuasiStatic,
}

/// What the quasi-static checks see now.
pub fn quasi_static_state(world: &World, steps: u64, criteria: QuasiStatic) -> PrepReport {
    let m = world.measure();
    let s = m.stress_pa;
    PrepReport {
        steps,
        normal_stress_pa: [-s.x_axis.x, -s.y_axis.y, -s.z_axis.z],
        unbalanced_force_ratio: world.unbalanced_force_ratio(),
        kinetic_over_elastic: world.kinetic_energy_in_contact()
            / world.elastic_energy().max(1e-300),
        total_kinetic_over_elastic: world.kinetic_energy() / world.elastic_energy().max(1e-300),
        solid_fraction: m.solid_fraction,
        coordination: m.coordination,
        criteria,
    }
}

impl PrepReport {
    /// Whether every criterion holds at target pressure `p0`.
    pub fn settled(&self, p0: f64) -> bool {
        let c = &self.criteria;
        self.normal_stress_pa
            .iter()
            .all(|s| (s / p0 - 1.0).abs() < c.axis_tolerance)
            && self.unbalanced_force_ratio < c.max_unbalanced
            && self.kinetic_over_elastic < c.max_kinetic_over_elastic
    }
}

/// Compact `world` isotropically to `c.pressure_pa` with its current friction and integrator
/// until it is quasi-static (module doc). The cell is left at rest. `on_step` sees the world
/// after every step.
pub fn compact(
    world: &mut World,
    c: &Compaction,
    mut on_step: impl FnMut(&World),
) -> Result<PrepReport, DemError> {
    let mut compactor = Compactor::new(*c, world);
    loop {
        if let Some(report) = compactor.step(world)? {
            return Ok(report);
        }
        on_step(world);
    }
}

/// The servo's largest rate: the compaction's, or half of what the grains can follow at the
/// world's time step, whichever is lower.
fn max_rate(c: &Compaction, world: &World) -> f64 {
    c.max_rate_per_s
        .min(0.5 * crate::dem::sanity::MAX_STRAIN_PER_STEP / world.dt)
}

/// The compaction of [`compact`] one step at a time, for callers that interleave it with
/// other work (the live viewer).
#[derive(Debug, Clone)]
pub struct Compactor {
    pub compaction: Compaction,
    servo: MixedControl,
    /// Steps taken.
    pub steps: u64,
}

impl Compactor {
    pub fn new(c: Compaction, world: &World) -> Self {
        let servo = MixedControl::isotropic(
            c.pressure_pa,
            max_rate(&c, world),
            c.response_steps * world.dt,
        );
        Self {
            compaction: c,
            servo,
            steps: 0,
        }
    }

    /// Check the criteria when due, then take one step. `Some(report)` when the packing is
    /// quasi-static (no step taken; the cell is left at rest); an error when it is not after
    /// `max_steps`.
    pub fn step(&mut self, world: &mut World) -> Result<Option<PrepReport>, DemError> {
        let c = &self.compaction;
        let steps = self.steps;
        if steps.is_multiple_of(c.criteria.check_every_steps.max(1)) {
            world.refresh_time_step();
            self.servo.response_s = c.response_steps * world.dt;
            self.servo.max_rate_per_s = max_rate(c, world);
            if steps > 0 {
                let report = quasi_static_state(world, steps, c.criteria);
                if report.settled(c.pressure_pa) {
                    world.set_velocity_gradient(DMat3::ZERO);
                    return Ok(Some(report));
                }
                if steps >= c.max_steps {
                    world.set_velocity_gradient(DMat3::ZERO);
                    return Err(DemError::Invalid(format!(
                        "compaction to {:e} Pa is not quasi-static after {steps} steps: normal \
                         stresses {:.4e} {:.4e} {:.4e} Pa, unbalanced force {:.2e} (max {:.0e}), \
                         kinetic/elastic {:.2e} (max {:.0e})",
                        c.pressure_pa,
                        report.normal_stress_pa[0],
                        report.normal_stress_pa[1],
                        report.normal_stress_pa[2],
                        report.unbalanced_force_ratio,
                        c.criteria.max_unbalanced,
                        report.kinetic_over_elastic,
                        c.criteria.max_kinetic_over_elastic,
                    )));
                }
            }
        }
        let l = self.servo.velocity_gradient(world, world.dt);
        world.set_velocity_gradient(l);
        world.step()?;
        self.steps += 1;
        Ok(None)
    }
}
