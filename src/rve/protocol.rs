//! Loading paths of the RVE lab (DESIGN.md stage 2), each quasi-static with its strain rate
//! set from a target inertial number `I = ε̇ d sqrt(ρ / p)` (d the grain's equivalent
//! diameter, ρ the grain density, p the confining pressure).
//!
//! Today: drained triaxial compression and extension at constant lateral stress (axial
//! strain rate imposed along z, the two lateral stresses held at −p by the servo of
//! `control`, no shear).

use crate::dem::{DemError, Measurement, World};

use super::control::{Drive, MixedControl};

/// Parameters of a triaxial test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triaxial {
    /// Confining (lateral) pressure, Pa, compression positive.
    pub pressure_pa: f64,
    /// Target inertial number of the axial loading.
    pub inertial_number: f64,
    /// Axial strain at which the test ends (∫ L_zz dt, magnitude).
    pub max_strain: f64,
    /// Extension (the axial stress drops below the lateral) instead of compression.
    pub extension: bool,
    /// Steps between samples.
    pub sample_steps: u64,
}

/// The axial strain rate (1/s) that gives inertial number `i` at pressure `p`.
pub fn strain_rate_for(world: &World, i: f64, pressure_pa: f64) -> f64 {
    let k = &world.kinds[0];
    let d = 2.0 * k.equivalent_radius_m;
    let rho = k.mass_kg / k.volume_m3;
    i / (d * (rho / pressure_pa).sqrt())
}

impl Triaxial {
    /// Run the test on `world`, calling `on_sample` every `sample_steps` steps; returns the
    /// samples.
    pub fn run(
        &self,
        world: &mut World,
        mut on_sample: impl FnMut(&World, &Measurement),
    ) -> Result<Vec<Measurement>, DemError> {
        let rate = strain_rate_for(world, self.inertial_number, self.pressure_pa);
        let axial = if self.extension { rate } else { -rate };
        let lateral = Drive::Stress {
            target_pa: -self.pressure_pa,
        };
        let none = Drive::Strain { rate_per_s: 0.0 };
        let drives = [
            lateral,
            lateral,
            Drive::Strain { rate_per_s: axial },
            none,
            none,
            none,
        ];
        // Lateral rates may need to exceed the axial one (dilatancy): cap at 20x. The servo
        // answers within 200 steps.
        let mut servo = MixedControl::new(drives, 20.0 * rate, 200.0 * world.dt);
        let start = world.cell.strain.z_axis.z;
        let mut samples = vec![world.measure()];
        let mut step = 0u64;
        while (world.cell.strain.z_axis.z - start).abs() < self.max_strain {
            let l = servo.velocity_gradient(world, world.dt);
            world.set_velocity_gradient(l);
            world.step()?;
            step += 1;
            if step.is_multiple_of(self.sample_steps) {
                let m = world.measure();
                on_sample(world, &m);
                samples.push(m);
            }
        }
        world.set_velocity_gradient(glam::DMat3::ZERO);
        Ok(samples)
    }
}
