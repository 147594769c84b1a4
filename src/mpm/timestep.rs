//! The explicit time step: `Δt = CFL · dx / (c + v_max)`, c the P-wave speed
//! sqrt((B + 4/3 μ)/ρ) at the material's stiffest moduli and v_max the fastest particle.

use rayon::prelude::*;

use super::Solver;

pub fn time_step(s: &Solver) -> f64 {
    let c = s.material.wave_speed_ms();
    // In parallel: the maximum does not depend on the order (at 2 threads this pass was
    // serial time in every step).
    let vmax = s
        .particles
        .v
        .par_iter()
        .with_min_len(4096)
        .map(|v| v.length_squared())
        .reduce(|| 0.0, f64::max)
        .sqrt();
    s.params.cfl * s.params.dx_m / (c + vmax)
}
