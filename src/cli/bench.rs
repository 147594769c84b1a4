//! `sandhom bench`: throughput figures printed as one JSON line, for side-by-side runs
//! against the peer codes (scripts/bench_dem_vs_yade.sh).

use std::time::Instant;

use anyhow::Result;
use clap::{Args, Subcommand, ValueEnum};
use glam::DMat3;
use sandhom::scene::dem::{
    ContactSpec, DemScene, GrainSpec, IntegratorSpec, LoadingSpec, PackingSpec,
};
use serde_json::json;

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchWhat,
}

#[derive(Subcommand)]
enum BenchWhat {
    /// DEM grain-steps per second on a dense periodic packing.
    Dem(DemBench),
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchShape {
    Sphere,
    Hexapod,
}

#[derive(Args)]
struct DemBench {
    #[arg(long, default_value_t = 1000)]
    grains: usize,
    #[arg(long, value_enum, default_value_t = BenchShape::Sphere)]
    shape: BenchShape,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Timed steps (after compaction).
    #[arg(long, default_value_t = 5000)]
    steps: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run(a: BenchArgs) -> Result<()> {
    match a.what {
        BenchWhat::Dem(b) => dem(b),
    }
}

/// The YADE peer's setup (R = 1 mm, 2650 kg/m3, linear kn = E R with E = 1e8 Pa,
/// kt/kn = 0.3, compaction at mu = 0 to 100 kPa), then triaxial loading at mu = 0.5 at the
/// peer's strain rate (inertial number 2.5e-4).
fn dem(b: DemBench) -> Result<()> {
    super::dem::init_threads(b.threads)?;
    let shape = match b.shape {
        BenchShape::Sphere => "sphere",
        BenchShape::Hexapod => "hexapod",
    };
    let rate = 2.5e-4 / (2e-3 * (2650.0f64 / 1e5).sqrt());
    let scene = DemScene {
        description: "bench".into(),
        grain: GrainSpec {
            shape: shape.into(),
            radius_m: Some(1e-3),
            size_m: None,
            aspect: None,
            density_kgm3: 2650.0,
        },
        packing: PackingSpec {
            grains: b.grains,
            seed: b.seed,
            initial_solid_fraction: if shape == "sphere" { 0.3 } else { 0.1 },
            pressure_pa: 1e5,
            compaction_friction: 0.0,
            max_compaction_rate_per_s: 20.0,
            compaction_local_damping: 0.3,
            axis_tolerance: 0.01,
            max_unbalanced: 1e-2,
            max_kinetic_over_elastic: 1e-4,
            max_compaction_steps: 2_000_000,
        },
        contact: ContactSpec {
            law: "linear".into(),
            kn_npm: None,
            kt_npm: None,
            kt_over_kn: 0.3,
            youngs_pa: Some(1e8),
            poisson: 0.25,
            friction: 0.5,
            restitution: 0.5,
        },
        integrator: IntegratorSpec::default(),
        loading: LoadingSpec {
            velocity_gradient_per_s: [[0.0; 3]; 3],
            strain: 1.0,
            output_interval_steps: 1000,
            rerun_interval_steps: 1000,
        },
    };
    let prep = Instant::now();
    let mut world = scene.prepare(std::path::Path::new("."), |_| {})?.world;
    let prepare_s = prep.elapsed().as_secs_f64();
    world.set_velocity_gradient(DMat3::from_diagonal(glam::DVec3::new(0.0, 0.0, -rate)));
    world.timers = Default::default();
    let m0 = world.measure();
    let start = Instant::now();
    let mut points = 0usize;
    for _ in 0..b.steps {
        world.step()?;
        points += world.pairs().iter().map(|p| p.points.len()).sum::<usize>();
    }
    let wall = start.elapsed().as_secs_f64();
    let t = world.timers;
    let line = json!({
        "bench": "dem",
        "shape": shape,
        "grains": b.grains,
        "threads": rayon::current_num_threads(),
        "steps": b.steps,
        "wall_s": wall,
        "grain_steps_per_s": b.grains as f64 * b.steps as f64 / wall,
        "contacts_per_s": points as f64 / wall,
        "mean_contact_points": points as f64 / b.steps as f64,
        "solid_fraction": m0.solid_fraction,
        "coordination": m0.coordination,
        "dt_s": world.dt,
        "prepare_s": prepare_s,
        "fraction_broad": t.broad_s / wall,
        "fraction_forces": t.forces_s / wall,
        "fraction_integrate": t.integrate_s / wall,
        "rebuilds": t.rebuilds,
    });
    println!("{line}");
    Ok(())
}
