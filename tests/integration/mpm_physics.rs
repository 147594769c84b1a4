//! The MPM solver against physics: conservation, wave speed, a column at rest, a layer on a
//! slope, rigid rotation.

use glam::{DMat3, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sandhom::material::Surface;
use sandhom::mpm::constitutive::Elastic;
use sandhom::mpm::{Collider, Material, Motion, Params, Particles, Shape, Solver};

const RHO: f64 = 1600.0;
const B: f64 = 1.667e7;
const MU: f64 = 7.69e6;

fn sand(phi: f64, c: f64) -> Material {
    Material::new(
        RHO,
        Elastic::Constant {
            bulk_pa: B,
            shear_pa: MU,
        },
        Surface::MohrCoulomb {
            friction_angle_deg: phi,
            cohesion_pa: c,
        },
        0.0,
    )
}

/// [`sand`] with Drucker–Prager's surface matched to Mohr–Coulomb's in compression
/// (the lane kernel updates it without the eigen-solve at sand's strains).
fn sand_dp(phi: f64, c: f64) -> Material {
    Material::new(
        RHO,
        Elastic::Constant {
            bulk_pa: B,
            shear_pa: MU,
        },
        Surface::matched_drucker_prager(phi, c),
        0.0,
    )
}

fn block(lo: DVec3, hi: DVec3, spacing: f64) -> Vec<DVec3> {
    let n = ((hi - lo) / spacing).floor();
    let mut out = Vec::new();
    for k in 0..n.z as usize {
        for j in 0..n.y as usize {
            for i in 0..n.x as usize {
                out.push(lo + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * spacing);
            }
        }
    }
    out
}

/// A rough (no-slip) floor at height `y`.
fn sticky_floor(y: f64) -> Collider {
    Collider {
        shape: Shape::Plane {
            point_m: [0.0, y, 0.0],
            normal: [0.0, 1.0, 0.0],
        },
        motion: Motion::Static,
        friction: f64::INFINITY,
    }
}

/// The bits of every entry of `m`, for comparing runs that must agree exactly.
fn bits(m: &[DMat3]) -> Vec<u64> {
    m.iter()
        .flat_map(|m| m.to_cols_array().map(f64::to_bits))
        .collect()
}

fn bits_f32(m: &[glam::Mat3]) -> Vec<u32> {
    m.iter()
        .flat_map(|m| m.to_cols_array().map(f32::to_bits))
        .collect()
}

fn params(dx: f64, cells: [usize; 3], gravity: DVec3) -> Params {
    Params {
        origin_m: DVec3::ZERO,
        dx_m: dx,
        cells,
        gravity_ms2: gravity,
        cfl: 0.4,
        wall_friction: 0.0,
        damping_per_s: 0.0,
    }
}

#[test]
fn transfers_conserve_mass_and_momentum() {
    let dx = 0.05;
    let pos = block(DVec3::splat(0.4), DVec3::splat(0.8), dx / 2.0);
    let mut parts = Particles::at_rest(pos, (dx / 2.0f64).powi(3), RHO);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for i in 0..parts.len() {
        parts.v[i] = DVec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ) * 0.1;
        let e = DMat3::from_cols_array(&std::array::from_fn(|_| rng.random_range(-1e-3..1e-3)));
        parts.fe[i] = DMat3::IDENTITY + e;
    }
    let mut s = Solver::new(
        params(dx, [24, 24, 24], DVec3::ZERO),
        sand(30.0, 1e9),
        vec![],
        parts,
    )
    .unwrap();
    // Give the particles the stress of their F_E.
    for i in 0..s.particles().len() {
        let u = sandhom::mpm::constitutive::update(&s.material, s.particles().fe[i]);
        s.particles_mut().tau[i] = u.tau.as_mat3();
    }
    let p0 = s.momentum();
    let m_particles = s.particles().mass_kg * s.particles().len() as f64;
    s.dt = sandhom::mpm::timestep::time_step(&s, None);
    sandhom::mpm::fast::p2g::particle_to_grid(&mut s);
    let m_grid: f64 = s.grid.nodes.iter().map(|n| n.mass()).sum();
    let p_grid: DVec3 = s.grid.nodes.iter().map(|n| n.momentum()).sum();
    assert!(
        ((m_grid - m_particles) / m_particles).abs() < 1e-12,
        "{m_grid} vs {m_particles}"
    );
    // The MLS stress forces sum to zero, so the grid momentum is the particles'.
    assert!(
        (p_grid - p0).length() < 1e-10 * p0.length().max(1e-3),
        "{p_grid:?} vs {p0:?}"
    );
    for _ in 0..20 {
        s.step().unwrap();
    }
    let p1 = s.momentum();
    println!("momentum {p0:?} -> {p1:?}");
    assert!(
        (p1 - p0).length() < 1e-9 * (m_particles * 0.1),
        "{p0:?} -> {p1:?}"
    );
}

#[test]
fn an_elastic_pulse_travels_at_the_p_wave_speed() {
    let dx = 0.02;
    let cells = [90, 10, 10];
    let lo = DVec3::new(3.0 * dx, 3.0 * dx, 3.0 * dx);
    let hi = DVec3::new(84.0 * dx, 7.0 * dx, 7.0 * dx);
    let spacing = dx / 2.0;
    let mut parts = Particles::at_rest(block(lo, hi, spacing), spacing.powi(3), RHO);
    let v0 = 0.01;
    for i in 0..parts.len() {
        if parts.x[i].x < lo.x + 0.1 {
            parts.v[i].x = v0;
        }
    }
    // Elastic (huge cohesion), laterally confined by frictionless planes on its four long
    // faces: a P-wave.
    let plane = |point: [f64; 3], normal: [f64; 3]| Collider {
        shape: Shape::Plane {
            point_m: point,
            normal,
        },
        motion: Motion::Static,
        friction: 0.0,
    };
    let walls = vec![
        plane([0.0, lo.y, 0.0], [0.0, 1.0, 0.0]),
        plane([0.0, hi.y, 0.0], [0.0, -1.0, 0.0]),
        plane([0.0, 0.0, lo.z], [0.0, 0.0, 1.0]),
        plane([0.0, 0.0, hi.z], [0.0, 0.0, -1.0]),
    ];
    let mut s = Solver::new(
        params(dx, cells, DVec3::ZERO),
        sand(30.0, 1e9),
        walls,
        parts,
    )
    .unwrap();
    let c = ((B + 4.0 / 3.0 * MU) / RHO).sqrt();
    let slab = |s: &Solver, x: f64| {
        let (mut sum, mut n) = (0.0, 0.0);
        for i in 0..s.particles().len() {
            if (s.particles().x[i].x - x).abs() < 0.5 * spacing + 1e-9 {
                sum += s.particles().v[i].x;
                n += 1.0;
            }
        }
        sum / n
    };
    let (xa, xb) = (lo.x + 0.5 + 0.25 * spacing, lo.x + 1.3 + 0.25 * spacing);
    let (mut ta, mut tb) = (None, None);
    while s.time_s < 2.0 / c && tb.is_none() {
        s.step().unwrap();
        if ta.is_none() && slab(&s, xa) > 0.25 * v0 {
            ta = Some(s.time_s);
        }
        if tb.is_none() && slab(&s, xb) > 0.25 * v0 {
            tb = Some(s.time_s);
        }
    }
    let speed = (xb - xa) / (tb.unwrap() - ta.unwrap());
    println!("pulse speed {speed:.2} m/s, theory {c:.2} m/s");
    assert!((speed / c - 1.0).abs() < 0.05, "{speed} vs {c}");
}

fn column_stress(material: Material) -> (f64, f64, f64) {
    let dx = 0.025;
    let cells = [14, 28, 14];
    let lo = DVec3::splat(3.0 * dx);
    let height = 0.5;
    let hi = DVec3::new(11.0 * dx, 3.0 * dx + height, 11.0 * dx);
    let spacing = dx / 2.0;
    let parts = Particles::at_rest(block(lo, hi, spacing), spacing.powi(3), RHO);
    let mut s = Solver::new(
        params(dx, cells, DVec3::new(0.0, -9.81, 0.0)),
        material,
        vec![],
        parts,
    )
    .unwrap();
    // Bring it to rest with grid damping, then measure undamped.
    s.params.damping_per_s = 150.0;
    while s.time_s < 0.3 {
        s.step().unwrap();
    }
    s.params.damping_per_s = 0.0;
    // Vertical stress of the particles at mid depth away from the side walls, averaged over
    // two windows.
    let top = hi.y;
    let window = |s: &mut Solver, until: f64| {
        let (mut sum, mut expect, mut n) = (0.0, 0.0, 0.0);
        while s.time_s < until {
            s.step().unwrap();
            for i in 0..s.particles().len() {
                let x = s.particles().x[i];
                let inner = x.x > lo.x + 2.0 * dx
                    && x.x < hi.x - 2.0 * dx
                    && x.z > lo.z + 2.0 * dx
                    && x.z < hi.z - 2.0 * dx;
                let depth = top - x.y;
                if inner && depth > 0.3 && depth < 0.45 {
                    let j = s.particles().fe[i].determinant();
                    sum += -f64::from(s.particles().tau[i].y_axis.y) / j;
                    expect += RHO * 9.81 * depth;
                    n += 1.0;
                }
            }
        }
        (sum / n, expect / n)
    };
    let (a, ea) = window(&mut s, 0.4);
    let _ = window(&mut s, 0.6);
    let (b, eb) = window(&mut s, 0.7);
    (a / ea, b / eb, (b - a) / a)
}

#[test]
fn a_column_at_rest_carries_its_weight_and_does_not_drift() {
    for (name, c, material) in [
        ("MC", 0.0, sand(30.0, 0.0)),
        ("MC", 5e3, sand(30.0, 5e3)),
        ("DP", 0.0, sand_dp(30.0, 0.0)),
        ("DP", 5e3, sand_dp(30.0, 5e3)),
    ] {
        let (early, late, drift) = column_stress(material);
        println!(
            "{name}, cohesion {c}: sigma_v / (rho g d) {early:.4} then {late:.4}, drift {drift:.4}"
        );
        assert!(
            (early - 1.0).abs() < 0.05 && (late - 1.0).abs() < 0.05,
            "{early} {late}"
        );
        assert!(drift.abs() < 0.02, "drift {drift}");
    }
}

fn layer_speed(tilt_deg: f64) -> f64 {
    let dx = 0.02;
    let cells = [80, 14, 8];
    let lo = DVec3::new(3.0 * dx, 3.0 * dx, 3.0 * dx);
    let hi = DVec3::new(3.0 * dx + 0.8, 3.0 * dx + 0.1, 5.0 * dx);
    let spacing = dx / 2.0;
    let parts = Particles::at_rest(block(lo, hi, spacing), spacing.powi(3), RHO);
    let t = tilt_deg.to_radians();
    // Tilting the plane = tilting gravity toward +x; the floor is sticky.
    let g = DVec3::new(9.81 * t.sin(), -9.81 * t.cos(), 0.0);
    let floor = sticky_floor(3.0 * dx);
    // By id: the solver reorders the particles in memory as it goes.
    let uphill: Vec<bool> = parts.x.iter().map(|x| x.x < lo.x + 0.4).collect();
    let mut s = Solver::new(params(dx, cells, g), sand(30.0, 0.0), vec![floor], parts).unwrap();
    while s.time_s < 0.4 {
        s.step().unwrap();
    }
    // The uphill half, away from the free downhill end.
    let p = &s.particles();
    let (sum, n) = p.v.iter().zip(&p.id).fold((0.0, 0), |(sum, n), (v, &id)| {
        if uphill[id as usize] {
            (sum + v.x, n + 1)
        } else {
            (sum, n)
        }
    });
    sum / n as f64
}

#[test]
fn sand_stays_on_a_slope_below_its_friction_angle_and_flows_above() {
    let below = layer_speed(20.0);
    let above = layer_speed(40.0);
    println!("mean downhill speed after 0.4 s: 20 deg {below:.4} m/s, 40 deg {above:.4} m/s");
    assert!(
        below.abs() < 0.02,
        "at 20 deg the layer moves at {below} m/s"
    );
    assert!(above > 0.2, "at 40 deg the layer only reaches {above} m/s");
}

#[test]
fn a_rigid_rotation_leaves_the_body_unstressed() {
    for (name, material) in [("MC", sand(30.0, 1e9)), ("DP", sand_dp(30.0, 1e9))] {
        rigid_rotation(name, material);
    }
}

fn rigid_rotation(name: &str, material: Material) {
    let dx = 0.05;
    let centre = DVec3::splat(0.6);
    let pos = block(centre - 0.2, centre + 0.2, dx / 2.0);
    let mut parts = Particles::at_rest(pos, (dx / 2.0f64).powi(3), RHO);
    let w = DVec3::new(0.3, 1.0, 0.2);
    for i in 0..parts.len() {
        parts.v[i] = w.cross(parts.x[i] - centre);
        parts.c[i] =
            DMat3::from_cols(w.cross(DVec3::X), w.cross(DVec3::Y), w.cross(DVec3::Z)).as_mat3();
    }
    let mut s = Solver::new(
        params(dx, [24, 24, 24], DVec3::ZERO),
        material,
        vec![],
        parts,
    )
    .unwrap();
    while s.time_s < 1.0 / w.length() {
        s.step().unwrap();
    }
    let worst = s
        .particles()
        .tau
        .iter()
        .map(|t| sandhom::math::frobenius(t.as_dmat3()))
        .fold(0.0, f64::max);
    println!(
        "{name}: after 1 rad of rigid rotation: largest |tau| {worst:.3e} Pa ({:.2e} of B)",
        worst / B
    );
    assert!(worst < 1e-4 * B, "{worst}");
}

/// Cell size of [`small_column`].
const COLUMN_DX: f64 = 0.025;

/// A column of `sand(30, 0)` 0.2 m wide and deep and `height` tall, at rest on a sticky
/// floor, 2 particles a cell across, under gravity on a grid of `cells` of [`COLUMN_DX`].
fn small_column(height: f64, cells: [usize; 3]) -> Solver {
    small_column_of(height, cells, sand(30.0, 0.0))
}

/// [`small_column`] of `material`.
fn small_column_of(height: f64, cells: [usize; 3], material: Material) -> Solver {
    let dx = COLUMN_DX;
    let lo = DVec3::splat(3.0 * dx);
    let spacing = dx / 2.0;
    let pos = block(lo, lo + DVec3::new(0.2, height, 0.2), spacing);
    let parts = Particles::at_rest(pos, spacing.powi(3), RHO);
    let p = params(dx, cells, DVec3::new(0.0, -9.81, 0.0));
    Solver::new(p, material, vec![sticky_floor(3.0 * dx)], parts).unwrap()
}

/// A collapsing column gives the same bits at 1 and 7 threads: positions, F_E, stress and
/// the plastic dissipation (summed in fixed runs of particles, not in rayon's split order);
/// of Mohr–Coulomb sand and of Drucker–Prager's (its groups of eight and sixteen taking
/// the logarithm's series or the eigen-solve).
#[test]
fn a_collapse_gives_the_same_bits_at_any_thread_count() {
    for material in [sand(30.0, 0.0), sand_dp(30.0, 0.0)] {
        collapse_bits(material);
    }
}

fn collapse_bits(material: Material) {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut s = small_column_of(0.4, [40, 24, 16], material.clone());
            for _ in 0..80 {
                s.step().unwrap();
            }
            s
        })
    };
    let (one, seven) = (run(1), run(7));
    // Many of the dissipation's runs (256 particles), split among the threads.
    assert!(
        one.particles().len() > 16 * 256,
        "{}",
        one.particles().len()
    );
    assert!(one.dissipated_j > 0.0, "the collapse has begun");
    assert_eq!(one.dissipated_j.to_bits(), seven.dissipated_j.to_bits());
    assert_eq!(bits(&one.particles().fe), bits(&seven.particles().fe));
    assert_eq!(
        bits_f32(&one.particles().tau),
        bits_f32(&seven.particles().tau)
    );
    assert!(one.particles().x == seven.particles().x);
}

/// A solver stepped in pools of different sizes in turn (the threads own the particles,
/// blocks and tiles by the pool of each step: `owner_bounds`) gives the bits of one stepped
/// at one thread throughout, the grid's nodes cleared between steps whichever pool listed
/// them.
#[test]
fn a_solver_moved_between_pools_gives_the_same_bits() {
    let pool = |n: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let (one, four, two) = (pool(1), pool(4), pool(2));
    let mut alone = small_column_of(0.4, [40, 24, 16], sand(30.0, 0.0));
    let mut moved = small_column_of(0.4, [40, 24, 16], sand(30.0, 0.0));
    for k in 0..30 {
        one.install(|| alone.step().unwrap());
        let p = [&four, &one, &two, &four, &two][k % 5];
        p.install(|| moved.step().unwrap());
    }
    assert!(alone.dissipated_j > 0.0, "the collapse has begun");
    assert_eq!(alone.dissipated_j.to_bits(), moved.dissipated_j.to_bits());
    assert_eq!(bits(&alone.particles().fe), bits(&moved.particles().fe));
    assert!(alone.particles().x == moved.particles().x);
    assert!(alone.grid.nodes == moved.grid.nodes);
}

/// A particle put off the grid between steps (`particles_mut`, which the solver does not
/// check) stops the next step's P2G with a panic that names it, at two threads as at one:
/// the thread that does not panic stops waiting for the blocks of the one that did.
#[test]
fn a_particle_put_off_the_grid_stops_p2g_at_two_threads_too() {
    for threads in [1, 2] {
        let (send, receive) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut s = small_column_of(0.4, [40, 24, 16], sand(30.0, 0.0));
            pool.install(|| s.step().unwrap());
            // The particle in the middle of memory: near the two threads' slabs' edge.
            let i = s.particles().len() / 2;
            s.particles_mut().x[i] = DVec3::new(-1.0, 0.1, 0.1);
            let stepped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| s.step())
            }));
            let _ = send.send(stepped.is_err());
        });
        let panicked = receive
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("the step neither finished nor panicked within a minute");
        assert!(panicked, "{threads} threads: the step went on");
    }
}

/// Each step's time step is the one of its particles' fastest: as the last G2P found it,
/// bit for bit the pass over the velocities, and after the velocities were changed
/// between steps (`particles_mut`), the changed ones'.
#[test]
fn the_time_step_follows_the_fastest_particle() {
    let mut s = small_column(0.3, [24, 24, 16]);
    for k in 0..30 {
        if k == 20 {
            s.particles_mut().v[7] = DVec3::new(0.0, -40.0, 0.0);
        }
        let fresh = sandhom::mpm::timestep::time_step(&s, None);
        s.step().unwrap();
        assert_eq!(s.dt.to_bits(), fresh.to_bits(), "step {k}");
        if k == 20 {
            let c = s.material.wave_speed_ms();
            let expect = s.params.cfl * s.params.dx_m / (c + 40.0);
            assert!((s.dt - expect).abs() < 1e-12 * expect, "{} {expect}", s.dt);
        }
    }
}

/// Positions changed between steps (`Solver::particles_mut`): P2G finds the particles no
/// longer in the block the last G2P sorted them into, sorts afresh, and the step is bit for
/// bit the step of a new solver started from the same state.
#[test]
fn particles_moved_between_steps_are_sorted_afresh() {
    let dx = COLUMN_DX;
    let mut moved = small_column(0.3, [40, 24, 24]);
    for _ in 0..20 {
        moved.step().unwrap();
    }
    // Off the keys' blocks for many particles (a block is 4 cells across).
    for x in moved.particles_mut().x.iter_mut() {
        *x += DVec3::new(1.3 * dx, 0.2 * dx, 2.6 * dx);
    }
    let mut fresh = Solver::new(
        moved.params,
        sand(30.0, 0.0),
        moved.colliders.clone(),
        moved.particles().clone(),
    )
    .unwrap();
    moved.step().unwrap();
    fresh.step().unwrap();
    assert_eq!(bits(&moved.particles().fe), bits(&fresh.particles().fe));
    assert_eq!(
        bits_f32(&moved.particles().tau),
        bits_f32(&fresh.particles().tau)
    );
    assert!(moved.particles().x == fresh.particles().x);
    assert!(moved.particles().v == fresh.particles().v);
}

/// The solver reorders its particles in memory by block every few steps; `id` follows each
/// particle, and the run is the run without reordering up to round-off: the node sums of
/// particles that changed block are taken in another order, and the constitutive kernel's
/// f32 middle (7 digits) turns a last-digit difference of its f64 input into one of its own
/// now and then. So positions within 1e-9 m (4e-8 of the largest travel, 2.3 cm) and F_E
/// within 1e-7 (f32's round-off, 6e-8); with an f64 kernel the two runs agreed to 4e-16 m
/// and 4e-14.
#[test]
fn reordered_particles_are_followed_by_id() {
    let (height, cells) = (0.4, [40, 28, 20]);
    let start = small_column(height, cells).particles().x.clone();
    let run = |every: u64| {
        let mut s = small_column(height, cells);
        // Sheared at up to 3 m/s, so that many particles cross into other blocks.
        let (p, floor) = (s.particles_mut(), 3.0 * COLUMN_DX);
        for (v, x) in p.v.iter_mut().zip(&p.x) {
            *v = DVec3::new(3.0 * (x.y - floor) / height, 0.0, 1.0);
        }
        s.reorder_every = every;
        for _ in 0..100 {
            s.step().unwrap();
        }
        s
    };
    let (kept, reordered) = (run(0), run(4));
    let ids = &reordered.particles().id;
    let identity = |ids: &[u32]| ids.iter().enumerate().all(|(k, &i)| i as usize == k);
    assert!(identity(&kept.particles().id));
    let moved = ids
        .iter()
        .enumerate()
        .filter(|&(k, &i)| i as usize != k)
        .count();
    assert!(
        moved > ids.len() / 2,
        "{moved} of {} particles reordered",
        ids.len()
    );
    let mut sorted = ids.clone();
    sorted.sort_unstable();
    assert!(identity(&sorted), "a permutation");
    let p = &reordered.particles();
    let (x, fe) = (p.by_id(&p.x), p.by_id(&p.fe));
    let worst = |d: &dyn Fn(usize) -> f64| (0..x.len()).map(d).fold(0.0, f64::max);
    let travel = worst(&|k| (kept.particles().x[k] - start[k]).length());
    let dx_worst = worst(&|k| (x[k] - kept.particles().x[k]).length());
    let fe_worst = worst(&|k| sandhom::math::frobenius(fe[k] - kept.particles().fe[k]));
    println!(
        "after 100 steps: largest travel {travel:.3e} m; reordered against kept: positions \
         {dx_worst:.3e} m, F_E {fe_worst:.3e}"
    );
    assert!(travel > 0.5 * COLUMN_DX, "{travel} m");
    assert!(dx_worst < 1e-9, "{dx_worst} m");
    assert!(fe_worst < 1e-7, "{fe_worst}");
}

#[test]
fn particles_whose_ids_are_not_a_permutation_are_refused() {
    let dx = 0.05;
    let mut parts = Particles::at_rest(
        block(DVec3::splat(0.3), DVec3::splat(0.5), dx / 2.0),
        (dx / 2.0f64).powi(3),
        RHO,
    );
    parts.id[1] = parts.id[0];
    let err = Solver::new(
        params(dx, [16, 16, 16], DVec3::ZERO),
        sand(30.0, 0.0),
        vec![],
        parts,
    )
    .err()
    .expect("a repeated id is refused");
    assert!(err.to_string().contains("ids"), "{err}");
}
