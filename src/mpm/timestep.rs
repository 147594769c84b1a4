//! The explicit time step: `Δt = CFL · dx / (c + v_max)`, c the P-wave speed
//! sqrt((B + 4/3 μ)/ρ) at the material's stiffest moduli and v_max the fastest particle
//! (found by the last G2P, `Solver::speed2`, or here where it is not known).

use rayon::prelude::*;

use super::{Material, Params, Solver};

/// The time step of `s`, its fastest particle's |v|² `speed2` if known (the last G2P's),
/// else found here.
pub fn time_step(s: &Solver, speed2: Option<f64>) -> f64 {
    // In parallel: the maximum does not depend on the order (at 2 threads this pass was
    // serial time in every step).
    let speed2 = speed2.unwrap_or_else(|| {
        (s.particles.v.par_iter())
            .with_min_len(4096)
            .map(|v| v.length_squared())
            .reduce(|| 0.0, f64::max)
    });
    time_step_for(&s.params, &s.material, speed2)
}

/// The formula of the module doc for grid `p`, material `m` and fastest |v|² `speed2`.
pub fn time_step_for(p: &Params, m: &Material, speed2: f64) -> f64 {
    p.cfl * p.dx_m / (m.wave_speed_ms() + speed2.sqrt())
}
