//! What a run will need, known before anything is built (docs/DESIGN.md, conventions: bad input
//! is refused, never an abort or a hang): the memory of the grid and the particles against the
//! machine's, and the number of time steps, each against a stated limit. A scene too large is
//! refused with the keys that size it, instead of aborting on an allocation or running for days.
//!
//! The memory is an estimate: every grid node (`(n_x + 1)(n_y + 1)(n_z + 1)`, [`Node`]'s bytes)
//! and [`PARTICLE_BYTES`] a particle.

use super::Node;

/// A particle's bytes: its state (position, velocity, C, F_E, τ, the eigen basis, plastic
/// strain, id: 276 bytes), the reorder's spare copy of it and the sort's keys.
pub const PARTICLE_BYTES: f64 = 600.0;

/// The most time steps a run may take (about a day at the benches' speed for a scene of
/// 10⁵ particles).
pub const MAX_STEPS: f64 = 1e8;

/// The memory a grid of `cells` and `particles` particles needs, bytes.
pub fn bytes(cells: [f64; 3], particles: f64) -> f64 {
    let nodes: f64 = cells.iter().map(|c| c + 1.0).product();
    nodes * std::mem::size_of::<Node>() as f64 + particles * PARTICLE_BYTES
}

/// The memory the machine has free now (Linux `MemAvailable`), bytes; `None` where it
/// cannot be read.
pub fn available_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// Refuse a grid of `cells` with `particles` that the machine cannot hold (or whose size is
/// not a number); `sized_by` names the keys to change.
pub fn check_memory(cells: [f64; 3], particles: f64, sized_by: &str) -> Result<(), String> {
    let need = bytes(cells, particles);
    let free = available_bytes().unwrap_or(f64::INFINITY);
    if need.is_finite() && need <= free && cells.iter().all(|c| *c >= 1.0) {
        return Ok(());
    }
    Err(format!(
        "the scene needs a grid of {:.3e} × {:.3e} × {:.3e} cells and about {:.3e} particles, \
         {:.3e} bytes, and this machine has {:.3e} bytes free; change {sized_by}",
        cells[0], cells[1], cells[2], particles, need, free
    ))
}

/// Refuse a run of `end_time_s` at the time step `dt_s` of the material at rest if it takes
/// more than [`MAX_STEPS`]; `sized_by` names the keys to change.
pub fn check_steps(end_time_s: f64, dt_s: f64, sized_by: &str) -> Result<(), String> {
    let steps = end_time_s / dt_s;
    if steps.is_finite() && steps <= MAX_STEPS {
        return Ok(());
    }
    Err(format!(
        "the run would take {steps:.3e} time steps of {dt_s:.3e} s to reach {end_time_s:e} s, \
         more than the {MAX_STEPS:e} allowed; change {sized_by}"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_past_the_machine_or_not_a_number_is_refused() {
        assert!(check_memory([10.0, 10.0, 10.0], 1e3, "k").is_ok());
        let e = check_memory([1e5, 1e5, 1e5], 1e3, "numerics.dx_m").unwrap_err();
        assert!(
            e.contains("numerics.dx_m") && e.contains("bytes free"),
            "{e}"
        );
        assert!(check_memory([f64::INFINITY, 1.0, 1.0], 1.0, "k").is_err());
        assert!(check_memory([f64::NAN, 1.0, 1.0], 1.0, "k").is_err());
        assert!(check_memory([10.0, 10.0, 10.0], f64::NAN, "k").is_err());
        assert!(check_steps(1.0, 1e-3, "k").is_ok());
        assert!(
            check_steps(1.0, 1e-9, "numerics.end_time_s")
                .unwrap_err()
                .contains("end_time_s")
        );
        assert!(check_steps(f64::INFINITY, 1e-3, "k").is_err());
    }
}
