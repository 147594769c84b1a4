//! Making packings: seeded random insertion without overlap, and a plain isotropic
//! compaction by an imposed strain rate. (The RVE lab's servo-controlled preparation builds on
//! these.)
//!
//! Insertion places grains one by one at uniform random positions and orientations in a cube
//! sized for the requested solid fraction, rejecting any that overlaps an earlier one (exact
//! shapes, not bounding spheres, so non-convex grains can reach useful fractions); candidates
//! come from a periodic hash grid. The random generator is ChaCha8 from the seed, so a
//! packing is reproducible on any machine.

use glam::{DQuat, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::body::{Body, GrainKind};
use super::cell::PeriodicCell;
use super::contact::geometry::{Placed, touches};
use super::world::{DemError, World};

/// A uniformly random rotation (Shoemake's method).
pub fn random_rotation(rng: &mut impl Rng) -> DQuat {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    DQuat::from_xyzw(
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    )
    .normalize()
}

/// `count` grains of `kind` at random in a cube whose side gives `solid_fraction`, none
/// overlapping. Fails if a grain finds no free spot in 20,000 tries (fraction too high).
pub fn random_loose(
    kind: &GrainKind,
    count: usize,
    solid_fraction: f64,
    seed: u64,
) -> Result<(PeriodicCell, Vec<Body>), DemError> {
    if count == 0 || !(solid_fraction > 0.0 && solid_fraction < 0.5) {
        return Err(DemError::Invalid(format!(
            "random insertion needs at least one grain and a solid fraction in (0, 0.5): got {count} and {solid_fraction}"
        )));
    }
    let side = (count as f64 * kind.volume_m3 / solid_fraction).cbrt();
    let cell = PeriodicCell::cube(side);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let reach = 2.0 * kind.bounding_radius_m;
    let bins = ((side / reach).floor() as usize).max(1);
    let bin_of = |x: DVec3| -> [usize; 3] {
        let s = cell.reduced(x);
        std::array::from_fn(|k| ((s[k] * bins as f64) as usize).min(bins - 1))
    };
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); bins * bins * bins];
    let index = |b: [usize; 3]| b[0] + bins * (b[1] + bins * b[2]);
    let mut bodies: Vec<Body> = Vec::with_capacity(count);
    let mut found = Vec::new();
    for g in 0..count {
        let mut placed = false;
        for _ in 0..20_000 {
            let x = DVec3::new(rng.random(), rng.random(), rng.random()) * side;
            let q = random_rotation(&mut rng);
            let here = Placed {
                shape: &kind.shape,
                position: x,
                orientation: q,
                curvature_radius_m: kind.equivalent_radius_m,
            };
            let b = bin_of(x);
            let mut free = true;
            'search: for dz in [bins - 1, 0, 1] {
                for dy in [bins - 1, 0, 1] {
                    for dx in [bins - 1, 0, 1] {
                        let nb = [(b[0] + dx) % bins, (b[1] + dy) % bins, (b[2] + dz) % bins];
                        for &o in &grid[index(nb)] {
                            let other = &bodies[o as usize];
                            // Nearest periodic image of the other grain.
                            let d = cell.reduced(other.position_m - x);
                            let d = d - d.round();
                            let y = x + cell.h() * d;
                            if (y - x).length() >= reach {
                                continue;
                            }
                            found.clear();
                            let there = Placed {
                                shape: &kind.shape,
                                position: y,
                                orientation: other.orientation,
                                curvature_radius_m: kind.equivalent_radius_m,
                            };
                            touches(here, there, &mut found);
                            if !found.is_empty() {
                                free = false;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if free {
                grid[index(b)].push(g as u32);
                bodies.push(Body::at_rest(0, x, q));
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(DemError::Invalid(format!(
                "random insertion found no free place for grain {g} of {count} at solid fraction {solid_fraction}; lower it"
            )));
        }
    }
    // Number the grains along a Morton curve, so neighbours sit close in memory.
    bodies.sort_by_cached_key(|b| morton(cell.reduced(b.position_m)));
    Ok((cell, bodies))
}

/// Morton (Z-order) code of reduced coordinates in [0, 1)³, 10 bits per axis.
fn morton(s: DVec3) -> u32 {
    let spread = |v: f64| -> u32 {
        let mut x = ((v.clamp(0.0, 0.999_999) * 1024.0) as u32) & 0x3ff;
        x = (x | (x << 16)) & 0x030000ff;
        x = (x | (x << 8)) & 0x0300f00f;
        x = (x | (x << 4)) & 0x030c30c3;
        (x | (x << 2)) & 0x09249249
    };
    spread(s.x) | (spread(s.y) << 1) | (spread(s.z) << 2)
}

/// Compact isotropically to the mean pressure `pressure_pa`: the strain rate follows the
/// pressure error, `rate = max_rate · clamp(1 − p / p0, −1, 1)` (compression positive), so the
/// cell closes fast while the packing is loose and slows down near the target. Ends when the
/// pressure is within 2% of the target and the kinetic energy is below 1e-3 of the elastic
/// energy (checked every 20 steps), with the cell at rest; fails after `max_steps`. Returns the
/// number of steps. `on_step` sees the world after every step.
pub fn compact(
    world: &mut World,
    pressure_pa: f64,
    max_rate_per_s: f64,
    max_steps: u64,
    mut on_step: impl FnMut(&World),
) -> Result<u64, DemError> {
    let pressure = |w: &World| {
        let s = w.stress();
        -(s.x_axis.x + s.y_axis.y + s.z_axis.z) / 3.0
    };
    let mut steps = 0;
    while steps < max_steps {
        if steps % 20 == 0 {
            world.refresh_time_step();
            let p = pressure(world);
            let settled = (p / pressure_pa - 1.0).abs() < 0.02
                && world.kinetic_energy() < 1e-3 * world.elastic_energy();
            if settled && steps > 0 {
                world.set_velocity_gradient(glam::DMat3::ZERO);
                return Ok(steps);
            }
            let rate = max_rate_per_s * (1.0 - p / pressure_pa).clamp(-1.0, 1.0);
            world.set_velocity_gradient(glam::DMat3::IDENTITY * -rate);
        }
        world.step()?;
        steps += 1;
        on_step(world);
    }
    world.set_velocity_gradient(glam::DMat3::ZERO);
    Err(DemError::Invalid(format!(
        "compaction to {pressure_pa} Pa did not settle in {max_steps} steps (pressure now {:.4e} Pa)",
        pressure(world)
    )))
}

/// A dense, quasi-static packing: `count` grains of `kind` inserted at solid fraction 0.3
/// (seeded), compacted frictionless with local damping 0.3 to `pressure_pa`, then given the
/// friction of `model` and the undamped `integrator`. What tests and benches start from.
pub fn dense_packing(
    kind: GrainKind,
    count: usize,
    pressure_pa: f64,
    model: super::contact::ContactModel,
    integrator: super::world::Integrator,
    seed: u64,
) -> Result<World, DemError> {
    let (cell, bodies) = random_loose(&kind, count, 0.3, seed)?;
    let friction = model.friction();
    let compaction = model.with_friction(0.0);
    let damped = super::world::Integrator {
        local_damping: 0.3,
        ..integrator
    };
    let mut w = World::new(cell, vec![kind], bodies, compaction, damped)?;
    compact(&mut w, pressure_pa, 20.0, 2_000_000, |_| {})?;
    w.set_friction(friction);
    w.integrator = integrator;
    w.ledger.start(w.kinetic_energy(), w.elastic_energy());
    Ok(w)
}
