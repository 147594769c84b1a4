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
    /// MPM particle-steps per second on the Taichi peer's column collapse.
    Mpm(MpmBench),
}

#[derive(Args)]
struct MpmBench {
    /// Grid cells per axis over the unit cube.
    #[arg(long, default_value_t = 64)]
    grid: usize,
    /// Particles per cell (a cube: 8 = 2 per axis).
    #[arg(long, default_value_t = 8)]
    particles_per_cell: usize,
    #[arg(long)]
    threads: Option<usize>,
    /// Untimed steps, then timed steps.
    #[arg(long, default_value_t = 20)]
    warmup: u64,
    #[arg(long, default_value_t = 300)]
    steps: u64,
    /// Repeat the run (warm-up and timed steps, each time from the same initial column) until
    /// the timed steps have taken this long, and report the rate over all of them: a window
    /// as long as the peer's repetitions, so both codes see the host's drift alike.
    #[arg(long, default_value_t = 0.0)]
    min_seconds: f64,
    /// Run the column with this material card (default: the peer's Drucker–Prager with
    /// constant moduli, below).
    #[arg(long)]
    material: Option<std::path::PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchShape {
    Sphere,
    Hexapod,
    Dolos,
    Dodecafang,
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
    /// Keep the compacted packing in this file: loaded when it was made with the same
    /// settings, else compacted and saved there (compaction takes longer than the run).
    #[arg(long)]
    packing: Option<std::path::PathBuf>,
}

pub fn run(a: BenchArgs) -> Result<()> {
    match a.what {
        BenchWhat::Dem(b) => dem(b),
        BenchWhat::Mpm(b) => mpm(b),
    }
}

/// The scene of the Taichi peer's bench (`taichi_sand3d.py --mode bench`, run beside sandhom by
/// `scripts/bench_mpm_vs_taichi.sh`): the unit cube on an n³ grid,
/// a column 0.2 m wide and 0.4 m high spanning the depth (z), against the back wall, Hencky
/// elasticity E = 3.537e5 Pa, ν = 0.3, ρ = 2200 kg/m3, Drucker–Prager φ = 30° without
/// cohesion (or the card of `--material`), CFL 0.3, gravity, sticky floor (the peer's default).
fn mpm(b: MpmBench) -> Result<()> {
    super::dem::in_pool(b.threads, || mpm_in_pool(b))
}

fn mpm_in_pool(b: MpmBench) -> Result<()> {
    use glam::DVec3;
    use sandhom::material::Surface;
    use sandhom::mpm::constitutive::Elastic;
    use sandhom::mpm::{Collider, Material, Motion, Params, Particles, Shape, Solver, Timers};
    let ppa = (b.particles_per_cell as f64).cbrt().round() as usize;
    if ppa.pow(3) != b.particles_per_cell || ppa == 0 {
        return Err(super::InputError(format!(
            "--particles-per-cell must be a cube (1, 8, 27), got {}",
            b.particles_per_cell
        ))
        .into());
    }
    let n = b.grid;
    let dx = 1.0 / n as f64;
    let spacing = dx / ppa as f64;

    let (e, nu) = (3.537e5, 0.3);
    let material = match &b.material {
        Some(path) => Material::from_card(&sandhom::material::MaterialCard::load(path)?),
        None => Material::new(
            2200.0,
            Elastic::Constant {
                bulk_pa: e / (3.0 * (1.0 - 2.0 * nu)),
                shear_pa: e / (2.0 * (1.0 + nu)),
            },
            Surface::matched_drucker_prager(30.0, 0.0),
            0.0,
        ),
    };
    let rho = material.density_kgm3();
    let wall = 3.0 * dx;
    let (w0, h0, depth) = (0.2, 0.4, 1.0 - 2.0 * wall);
    let (nx, ny, nz) = (
        (w0 / spacing).round() as usize,
        (h0 / spacing).round() as usize,
        (depth / spacing).round() as usize,
    );
    sandhom::mpm::size::check_memory(
        [n as f64; 3],
        nx as f64 * ny as f64 * nz as f64,
        "--grid or --particles-per-cell",
    )
    .map_err(super::InputError)?;
    let mut pos = Vec::with_capacity(nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                pos.push(
                    DVec3::new(wall, wall, wall)
                        + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * spacing,
                );
            }
        }
    }
    let particles = Particles::at_rest(pos, spacing.powi(3), rho);
    let floor = Collider {
        shape: Shape::Plane {
            point_m: [0.0, wall, 0.0],
            normal: [0.0, 1.0, 0.0],
        },
        motion: Motion::Static,
        friction: f64::INFINITY,
    };
    let params = Params {
        origin_m: DVec3::ZERO,
        dx_m: dx,
        cells: [n, n, n],
        gravity_ms2: DVec3::new(0.0, -9.81, 0.0),
        cfl: 0.3,
        wall_friction: 0.0,
        damping_per_s: 0.0,
    };
    // Each repetition from the same initial column: the peer's state at the same step.
    let (mut reps, mut timers, mut wall_s) = (Vec::new(), Timers::default(), 0.0);
    // The solver keeps every particle (one leaving the grid is an error).
    let (count, mut dt_s) = (particles.len(), 0.0);
    // The first hand-over of a process took 1–6 µs a trip (the pool's threads starting up):
    // not a placement, left out.
    let _ = core_round_trip_ns();
    let mut round_trips = Vec::new();
    while reps.is_empty() || wall_s < b.min_seconds {
        round_trips.extend(core_round_trip_ns());
        let mut s = Solver::new(
            params,
            material.clone(),
            vec![floor.clone()],
            particles.clone(),
        )?;
        for _ in 0..b.warmup {
            s.step()?;
        }
        s.timers = Default::default();
        let start = Instant::now();
        for _ in 0..b.steps {
            s.step()?;
        }
        let rep_s = start.elapsed().as_secs_f64();
        dt_s = s.dt;
        reps.push(count as f64 * b.steps as f64 / rep_s);
        timers.add(&s.timers);
        wall_s += rep_s;
    }
    round_trips.extend(core_round_trip_ns());
    let steps = b.steps * reps.len() as u64;
    println!(
        "{}",
        json!({
            "bench": "mpm",
            "material": b.material.as_ref().map(|p| p.display().to_string()),
            "particles": count,
            "grid": n,
            "particles_per_cell": b.particles_per_cell,
            "threads": rayon::current_num_threads(),
            "vector_build": sandhom::math::mpm_vector_build(),
            "steps": steps,
            "wall_s": wall_s,
            "particle_steps_per_s": count as f64 * steps as f64 / wall_s,
            "reps": reps.len(),
            "rep_particle_steps_per_s": reps,
            "timers": timers,
            "dt_s": dt_s,
            "core_round_trip_ns": round_trips,
        })
    );
    Ok(())
}

/// The YADE peer's setup (R = 1 mm, 2650 kg/m3, linear kn = E R with E = 1e8 Pa,
/// kt/kn = 0.3, compaction at mu = 0 to 100 kPa), then triaxial loading at mu = 0.5 at the
/// peer's strain rate (inertial number 2.5e-4).
fn dem(b: DemBench) -> Result<()> {
    super::dem::in_pool(b.threads, || dem_in_pool(b))
}

fn dem_in_pool(b: DemBench) -> Result<()> {
    let shape = match b.shape {
        BenchShape::Sphere => "sphere",
        BenchShape::Hexapod => "hexapod",
        BenchShape::Dolos => "dolos",
        BenchShape::Dodecafang => "dodecafang",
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
            // The YADE peer stops at the stress and unbalanced-force checks alone; a 10,000-
            // sphere packing takes more than 10^5 steps to reach 1e-4 (the study default).
            max_kinetic_over_elastic: 1e-2,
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
    let plan = scene.packing_plan(std::path::Path::new("."))?;
    let mut world = plan
        .prepare(b.packing.as_deref(), |w| {
            // Compaction can take minutes for large packings: say where it is.
            if w.step.is_multiple_of(20_000) {
                let r = sandhom::rve::prepare::quasi_static_state(w, w.step, Default::default());
                let s = r.normal_stress_pa;
                eprintln!(
                    "compaction step {}: solid fraction {:.4}, normal stresses {:.3e} {:.3e} \
                     {:.3e} Pa, unbalanced {:.2e}, kinetic/elastic {:.2e}",
                    w.step,
                    r.solid_fraction,
                    s[0],
                    s[1],
                    s[2],
                    r.unbalanced_force_ratio,
                    r.kinetic_over_elastic
                );
            }
        })?
        .world;
    let prepare_s = prep.elapsed().as_secs_f64();
    world.set_velocity_gradient(DMat3::from_diagonal(glam::DVec3::new(0.0, 0.0, -rate)));
    world.timers = Default::default();
    let m0 = world.measure();
    let start = Instant::now();
    let mut points = 0usize;
    for _ in 0..b.steps {
        world.step()?;
        points += world.contact_points();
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
        "candidate_pairs": world.pairs().len(),
        "rod_pairs": world.listed_rod_pairs(),
        "solid_fraction": m0.solid_fraction,
        "coordination": m0.coordination,
        "dt_s": world.dt,
        "prepare_s": prepare_s,
        "fraction_broad": t.broad_s / wall,
        "fraction_forces": t.forces_s / wall,
        "fraction_integrate": t.integrate_s / wall,
        "rebuilds": t.rebuilds,
        "grain": grain_json(&world),
    });
    println!("{line}");
    Ok(())
}

/// What a peer needs to build the bench's grain itself: mass, principal moments, the linear
/// normal stiffness, and for capsule grains their capsules in the body frame (principal axes,
/// centroid at the origin), each `[a, b, radius]` in metres.
fn grain_json(world: &sandhom::dem::World) -> serde_json::Value {
    let k = &world.kinds[0];
    let capsules: Vec<_> = match &k.shape {
        sandhom::dem::BodyShape::Capsules(c) => c
            .iter()
            .map(|c| json!([c.a_m.to_array(), c.b_m.to_array(), c.radius_m]))
            .collect(),
        _ => Vec::new(),
    };
    let kn = match world.model.law() {
        sandhom::dem::Law::Linear { kn_npm, .. } => Some(kn_npm),
        _ => None,
    };
    json!({
        "mass_kg": k.mass_kg,
        "principal_moments_kgm2": k.inertia_kgm2.to_array(),
        "equivalent_radius_m": k.equivalent_radius_m,
        "kn_npm": kn,
        "body_capsules_m": capsules,
    })
}

/// How far apart the pool's first two threads run: the mean round trip (ns) of a value
/// handed from one to the other and back through one cache line, 20,000 times or for 50 ms
/// if that comes first (a loaded machine's threads wait for the scheduler); `None` with one
/// thread. On this project's 2-vCPU host the figure moves between about 60–80 ns and 400–500
/// ns within minutes (the host moves the vCPUs), and the 2-thread MPM bench with it: about 45
/// ns a particle-step near, 54 far, while one thread is unchanged. Measured before each
/// repetition and after the last, so that each figure can be read with its placement.
fn core_round_trip_ns() -> Option<f64> {
    use std::sync::atomic::{AtomicU64, Ordering};
    const TRIPS: u64 = 20_000;
    const LIMIT_S: f64 = 0.05;
    const STOP: u64 = u64::MAX;
    if rayon::current_num_threads() < 2 {
        return None;
    }
    let ball = AtomicU64::new(0);
    let times = rayon::broadcast(|ctx| {
        // Thread 0 serves odd values, thread 1 returns even ones; others sit out. Timed from
        // thread 0's second serve: the first waits for thread 1 to take the broadcast.
        let (serve, wait_for) = match ctx.index() {
            0 => (1, 0),
            1 => (2, 1),
            _ => return None,
        };
        let mut start = Instant::now();
        for i in 0..=TRIPS {
            loop {
                match ball.load(Ordering::Acquire) {
                    b if b == 2 * i + wait_for => break,
                    STOP => return None,
                    _ => std::hint::spin_loop(),
                }
            }
            if i == 1 {
                start = Instant::now();
            }
            if serve == 1 && i > 1 && start.elapsed().as_secs_f64() > LIMIT_S {
                ball.store(STOP, Ordering::Release);
                return Some(start.elapsed().as_secs_f64() / (i - 1) as f64);
            }
            ball.store(2 * i + serve, Ordering::Release);
        }
        (serve == 1).then(|| start.elapsed().as_secs_f64() / TRIPS as f64)
    });
    let s = times.into_iter().flatten().next()?;
    Some(s * 1e9)
}
