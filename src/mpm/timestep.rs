//! The explicit time step: `Δt = CFL · dx / (c + v_max)`, c the P-wave speed
//! sqrt((B + 4/3 μ)/ρ) at the material's stiffest moduli and v_max the fastest particle.

use super::Solver;

pub fn time_step(s: &Solver) -> f64 {
    let c = s.material.wave_speed_ms();
    let vmax = s
        .particles
        .v
        .iter()
        .map(|v| v.length_squared())
        .fold(0.0, f64::max)
        .sqrt();
    s.params.cfl * s.params.dx_m / (c + vmax)
}
