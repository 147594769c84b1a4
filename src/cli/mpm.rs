//! `sandhom mpm`: run a material card in an MPM scene; summary.json, series.csv, optional
//! `.npy` frames and a Rerun recording.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use rayon::prelude::*;
use sandhom::analysis::slope::slope_angle_deg;
use sandhom::export::npy::write_frame;
use sandhom::material::MaterialCard;
use sandhom::mpm::{Material, Particles, Solver};
use sandhom::output::{CsvWriter, claim_run_folder, refuse_inputs, write_json};
use sandhom::scene::SceneError;
use sandhom::scene::mpm::{Measure, MpmScene};
use sandhom::viz::Recorder;
use serde_json::json;

use super::InputError;
use super::dem::{in_pool, progress};

#[derive(Args)]
pub struct MpmArgs {
    /// Scene file (TOML, see scenes/README.md).
    #[arg(long)]
    pub(crate) scene: PathBuf,
    /// Material card (TOML, see src/material/card.rs).
    #[arg(long)]
    pub(crate) material: PathBuf,
    /// Override a scene value: key=value (aliases: aspect, dx_m, end_time_s).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) sets: Vec<String>,
    #[arg(long)]
    pub(crate) out: PathBuf,
    #[arg(long)]
    pub(crate) rrd: Option<PathBuf>,
    /// Write this many frames of positions and F_E as .npy, evenly over the run.
    #[arg(long)]
    pub(crate) frames: Option<usize>,
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Replace an earlier run in the output folder (its series.csv, summary.json, frames/);
    /// without it such a folder is refused.
    #[arg(long)]
    pub(crate) overwrite: bool,
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

pub fn run(a: MpmArgs) -> Result<()> {
    in_pool(a.threads, || run_in_pool(a))
}

fn run_in_pool(a: MpmArgs) -> Result<()> {
    let scene = MpmScene::load(&a.scene, &a.sets)?;
    let card = MaterialCard::load(&a.material)?;
    let (series, summary) = (a.out.join("series.csv"), a.out.join("summary.json"));
    let mut outputs = vec![series.as_path(), summary.as_path()];
    outputs.extend(a.rrd.as_deref());
    refuse_inputs(
        &outputs,
        &[
            (a.scene.as_path(), "the scene"),
            (a.material.as_path(), "the material card"),
        ],
    )?;
    claim_run_folder(
        &a.out,
        &["summary.json", "series.csv", "frames"],
        a.overwrite,
    )?;
    let material = Material::from_card(&card);
    let invalid = |message: String| SceneError::Invalid {
        path: a.scene.clone(),
        message,
    };
    let setup = scene.setup().map_err(invalid)?;
    let dt_at_rest = sandhom::mpm::timestep::time_step_for(&setup.params, &material, 0.0);
    sandhom::mpm::size::check_steps(
        scene.numerics.end_time_s,
        dt_at_rest,
        "numerics.end_time_s or numerics.dx_m (or the card's moduli and density, which set the time step)",
    )
    .map_err(invalid)?;
    let particles = Particles::at_rest(
        setup.positions,
        setup.particle_volume_m3,
        material.density_kgm3(),
    );
    if particles.is_empty() {
        return Err(InputError(
            "the scene makes no particles (check its sizes against dx_m)".into(),
        )
        .into());
    }
    let mut solver = Solver::new(setup.params, material, setup.colliders, particles)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut series = CsvWriter::create(
        &a.out.join("series.csv"),
        &[
            "step",
            "time_s",
            "dt_s",
            "kinetic_j",
            "dissipated_j",
            "max_speed_ms",
            "p99_speed_ms",
            "slope_deg",
            "container_deg",
        ],
    )?;
    let recorder = match &a.rrd {
        Some(p) => {
            Some(Recorder::to_file(p).with_context(|| format!("recording {}", p.display()))?)
        }
        None => None,
    };
    let frames_dir = a.out.join("frames");
    // --frames 0 asks for no frames.
    let frames = a.frames.filter(|&f| f > 0);
    if frames.is_some() {
        std::fs::create_dir_all(&frames_dir)?;
    }
    let n = &scene.numerics;
    let p = solver.params;
    let extent = p.cells.iter().copied().max().unwrap_or(1) as f64 * p.dx_m;
    let started = Instant::now();
    let bar = progress(1000, "mpm");
    let mut next_sample = 0.0;
    let mut next_frame = 0.0;
    let frame_every = frames.map(|f| n.end_time_s / f as f64);
    let mut frame_index = 0usize;
    let mut slopes: Vec<(f64, f64, f64)> = Vec::new(); // (t, slope, container)
    let mut failure_angle: Option<(f64, f64, f64)> = None;
    let mut at_rest = false;
    let mut blow_up: Option<anyhow::Error> = None;
    let mut pressure_range = card
        .fit
        .as_ref()
        .and_then(|f| f.pressure_range_pa)
        .map(PressureRange::new);
    loop {
        let t = solver.time_s;
        if t >= next_sample {
            next_sample += n.frame_interval_s;
            let parts = solver.particles();
            let speeds: Vec<f64> = parts.v.iter().map(|v| v.length()).collect();
            let vmax = speeds.iter().copied().fold(0.0, f64::max);
            let p99 = percentile(speeds, 0.99);
            let xy: Vec<(f64, f64)> = parts.x.iter().map(|x| (x.x, x.y)).collect();
            let slope = slope_angle_deg(&xy, p.dx_m).unwrap_or(f64::NAN);
            let container = match setup.measure {
                Measure::Slope { motion_index } => {
                    solver.colliders[motion_index].motion.angle_deg(t)
                }
                _ => f64::NAN,
            };
            series.row(&[
                solver.step.to_string(),
                format!("{t:.6e}"),
                format!("{:.6e}", solver.dt),
                format!("{:.6e}", solver.kinetic_energy()),
                format!("{:.6e}", solver.dissipated_j),
                format!("{vmax:.6e}"),
                format!("{p99:.6e}"),
                format!("{slope:.4}"),
                format!("{container:.4}"),
            ])?;
            slopes.push((t, slope, container));
            if let Measure::Slope { .. } = setup.measure
                && failure_angle.is_none()
                && container > 1.0
                && (slope.abs() - container).abs() > 1.0
            {
                failure_angle = Some((t, slope.abs(), container));
            }
            if let Some(r) = &recorder {
                r.log_mpm(&solver, extent)?;
            }
            bar.set_position((1000.0 * t / n.end_time_s).min(1000.0) as u64);
            if let Some(v_rest) = n.rest_speed_ms
                && t >= n.min_time_s
                && p99 < v_rest
            {
                at_rest = true;
            }
        }
        if let Some(every) = frame_every
            && t >= next_frame
        {
            next_frame += every;
            // In creation order, so that row k of every frame is the same particle.
            let parts = solver.particles();
            write_frame(
                &frames_dir,
                frame_index,
                &parts.by_id(&parts.x),
                &parts.by_id(&parts.fe),
            )
            .with_context(|| format!("writing frame {frame_index}"))?;
            frame_index += 1;
        }
        if t >= n.end_time_s || at_rest {
            break;
        }
        if let Some(range) = &mut pressure_range
            && solver.step.is_multiple_of(PRESSURE_SAMPLE_STEPS)
        {
            range.sample(solver.particles());
        }
        if let Err(e) = solver.step() {
            blow_up = Some(e.into());
            break;
        }
    }
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let parts = solver.particles();
    let mut summary = json!({
        "scene": a.scene,
        "material": a.material,
        "sets": a.sets,
        "particles": parts.len(),
        "grid": p.cells,
        "dx_m": p.dx_m,
        "steps": solver.step,
        "time_s": solver.time_s,
        "at_rest": at_rest,
        "wall_s": wall,
        "particle_steps_per_s": parts.len() as f64 * solver.step as f64 / wall.max(1e-9),
        "timers": solver.timers,
        "threads": rayon::current_num_threads(),
        "vector_build": sandhom::math::mpm_vector_build(),
        "dissipated_j": solver.dissipated_j,
        "frames_written": frame_index,
        "runout_m": null,
        "runout_normalized": null,
        "final_slope_deg": null,
    });
    let xy: Vec<(f64, f64)> = parts.x.iter().map(|x| (x.x, x.y)).collect();
    match setup.measure {
        Measure::Column { x0_m, y0_m, l0_m } => {
            // A particle stands for a cube of the lattice spacing: the deposit ends half a
            // spacing beyond its outermost centres (99.9th percentile: a stray particle does
            // not set the runout).
            let half = 0.5 * parts.volume_m3.cbrt();
            let front = percentile(parts.x.iter().map(|x| x.x).collect(), 0.999) + half - x0_m;
            let height = percentile(parts.x.iter().map(|x| x.y).collect(), 0.999) + half - y0_m;
            summary["runout_m"] = json!(front);
            summary["runout_normalized"] = json!((front - l0_m) / l0_m);
            summary["final_height_m"] = json!(height);
            summary["initial_length_m"] = json!(l0_m);
            summary["final_slope_deg"] = json!(slope_angle_deg(&xy, p.dx_m).map(f64::abs));
        }
        Measure::Slope { .. } => {
            summary["final_slope_deg"] = json!(failure_angle.map(|f| f.1));
            summary["failure"] = json!(
                failure_angle
                    .map(|(t, s, c)| json!({"time_s": t, "slope_deg": s, "container_deg": c}))
            );
        }
        Measure::Drum { measure_after_s } => {
            let v: Vec<f64> = slopes
                .iter()
                .filter(|s| s.0 >= measure_after_s && s.1.is_finite())
                .map(|s| s.1.abs())
                .collect();
            let mean = (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
            summary["final_slope_deg"] = json!(mean);
            summary["dynamic_angle_samples"] = json!(v.len());
        }
    }
    if let Some(range) = &pressure_range {
        summary["card_pressure_range"] = range.summary();
        if let Some(warning) = range.warning() {
            eprintln!("warning: {warning}");
        }
    }
    if let Some(e) = &blow_up {
        summary["error"] = json!(format!("{e:#}"));
    }
    write_json(&a.out.join("summary.json"), &summary)?;
    if let Some(r) = &recorder {
        r.finish()?;
    }
    if let Some(e) = blow_up {
        return Err(e.context(format!(
            "the run stopped; {} frames kept in {}",
            frame_index,
            a.out.display()
        )));
    }
    eprintln!(
        "mpm: {} particles, grid {:?}, {} steps, {:.1} s simulated in {:.1} s ({:.3e} particle-steps/s); runout {} final slope {} deg; wrote {}",
        parts.len(),
        p.cells,
        solver.step,
        solver.time_s,
        wall,
        parts.len() as f64 * solver.step as f64 / wall.max(1e-9),
        summary["runout_normalized"],
        summary["final_slope_deg"],
        a.out.display()
    );
    Ok(())
}

/// Steps between the samples of the particles' pressures against the card's range.
const PRESSURE_SAMPLE_STEPS: u64 = 10;

/// How much of a run lay outside the pressures its card was fitted at (the card's
/// `fit.pressure_range_pa`): particle-steps sampled every [`PRESSURE_SAMPLE_STEPS`] steps.
struct PressureRange {
    range_pa: [f64; 2],
    below: u64,
    above: u64,
    sampled: u64,
}

impl PressureRange {
    fn new(range_pa: [f64; 2]) -> Self {
        Self {
            range_pa,
            below: 0,
            above: 0,
            sampled: 0,
        }
    }

    fn sample(&mut self, parts: &Particles) {
        let [lo, hi] = self.range_pa;
        let (below, above) = (0..parts.len())
            .into_par_iter()
            .map(|i| {
                let p = parts.pressure(i);
                (u64::from(p < lo), u64::from(p > hi))
            })
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        self.below += below;
        self.above += above;
        self.sampled += parts.len() as u64;
    }

    fn share(&self, n: u64) -> f64 {
        n as f64 / self.sampled.max(1) as f64
    }

    fn summary(&self) -> serde_json::Value {
        json!({
            "range_pa": self.range_pa,
            "particle_steps_sampled": self.sampled,
            "sample_every_steps": PRESSURE_SAMPLE_STEPS,
            "share_below": self.share(self.below),
            "share_above": self.share(self.above),
        })
    }

    /// A line for stderr when a tenth or more of the run extrapolated.
    fn warning(&self) -> Option<String> {
        let outside = self.share(self.below + self.above);
        (outside >= 0.1).then(|| {
            format!(
                "{:.0}% of the particle-steps had a pressure outside the {:.3e} to {:.3e} Pa the \
                 card was fitted at ({:.0}% below, {:.0}% above): the scene extrapolates the card",
                100.0 * outside,
                self.range_pa[0],
                self.range_pa[1],
                100.0 * self.share(self.below),
                100.0 * self.share(self.above)
            )
        })
    }
}
