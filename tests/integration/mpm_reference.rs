//! The fast MPM step against the reference step (`sandhom::mpm::reference`): the shipped
//! column collapse (`scenes/column_collapse.toml`) run by both from the same particles, with
//! the shipped Mohr–Coulomb card and with Drucker–Prager matched to it (which the fast
//! constitutive kernel takes by its own series path at sand's strains), and with every kind
//! of fitted card: the elasticity curves `sandhom demo` fits, under Mohr–Coulomb, F at b = 1
//! (which the kernel takes as Mohr–Coulomb), F at b < 1 (its envelope tabulated, the edges
//! solved in the lanes) and Drucker–Prager.
//!
//! The two solve the same equations and differ in round-off only: the fast path keeps the
//! affine field C and the stress τ in f32 (relative round-off 6e-8 each step), takes the
//! constitutive update with an f32 middle and sums each node's shares in another order with
//! fused multiply-adds. Carried over `STEPS` steps and added up, that round-off bounds the
//! relative drift of stresses and velocities by about `STEPS` × 6e-8 = 3e-5, and of positions
//! by that times the distance the fastest particle moved (under a cell): the tolerances are
//! three times those bounds. What a mistake gives is far larger: a wrong weight, sign or
//! index moves particles by a good part of a cell within a few steps.
//!
//! Measured (x86-64, AVX2): after 500 steps the Mohr–Coulomb column is 3e-8 dx, 2e-7 of the
//! fastest speed and 7e-6 of the largest stress apart; the drift grows about linearly with
//! the steps up to 1.7e-5 of the stress at step 1,400. At about step 1,500 a few particles
//! near the floor start to yield one step apart in the two runs (a threshold, which
//! round-off moves), and their stresses then differ by that step's plastic correction (2% to
//! 7% of the largest stress) while positions and velocities still agree to 1e-5: so the
//! comparison is made before that, at `STEPS`.

use std::path::Path;

use glam::{DMat3, DVec3};
use sandhom::material::{MaterialCard, Surface};
use sandhom::mpm::constitutive::Elastic;
use sandhom::mpm::reference::Reference;
use sandhom::mpm::{Material, Particles, Solver};
use sandhom::scene::mpm::MpmScene;

const STEPS: usize = 500;
/// 3 × STEPS × 6e-8 (module doc), rounded up.
const STRESS_TOL: f64 = 1e-4;
const VELOCITY_TOL: f64 = 1e-4;
/// [`STRESS_TOL`] times the cell the fastest particle moves at most in `STEPS` steps.
const POSITION_TOL: f64 = 1e-4;

/// How far the fast path and the reference are apart after `STEPS` steps of the column
/// collapse with `material`: (positions over dx, velocities over the fastest, stresses over
/// the largest), and the fast solver's time.
fn apart(material: Material) -> ([f64; 3], f64) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = MpmScene::load(&root.join("scenes/column_collapse.toml"), &[]).unwrap();
    let setup = scene.setup().unwrap();
    let particles = Particles::at_rest(
        setup.positions,
        setup.particle_volume_m3,
        material.density_kgm3(),
    );
    let mut reference = Reference::new(
        setup.params,
        material.clone(),
        setup.colliders.clone(),
        &particles,
    )
    .unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut fast = Solver::new(setup.params, material, setup.colliders, particles).unwrap();
    pool.install(|| {
        for _ in 0..STEPS {
            fast.step().unwrap();
        }
    });
    for _ in 0..STEPS {
        reference.step().unwrap();
    }
    let parts = fast.particles();
    let x = parts.by_id(&parts.x);
    let v = parts.by_id(&parts.v);
    let tau: Vec<_> = parts
        .by_id(&parts.tau)
        .iter()
        .map(|t| t.as_dmat3())
        .collect();
    let max_diff = |a: &[DVec3], b: &[DVec3]| {
        a.iter()
            .zip(b)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max)
    };
    let dx = setup.params.dx_m;
    let fastest = reference.v.iter().map(|v| v.length()).fold(0.0, f64::max);
    // The largest entry of a stress, in magnitude.
    let max_abs = |m: DMat3| m.to_cols_array().iter().fold(0.0f64, |a, e| a.max(e.abs()));
    let largest = reference
        .tau
        .iter()
        .map(|t| max_abs(*t))
        .fold(0.0, f64::max);
    let stress = (tau.iter().zip(&reference.tau))
        .map(|(a, b)| max_abs(*a - *b))
        .fold(0.0, f64::max);
    assert!(
        fastest > 0.05 && largest > 1e3,
        "the column moved and is stressed"
    );
    (
        [
            max_diff(&x, &reference.x) / dx,
            max_diff(&v, &reference.v) / fastest,
            stress / largest,
        ],
        fast.time_s,
    )
}

fn check(name: &str, material: Material) {
    let ([x, v, s], t) = apart(material);
    eprintln!(
        "{name}: after {STEPS} steps ({t:.4} s) positions {x:.2e} dx, velocities {v:.2e} of \
         the fastest, stresses {s:.2e} of the largest apart"
    );
    assert!(x < POSITION_TOL, "{name}: positions {x:e} dx apart");
    assert!(
        v < VELOCITY_TOL,
        "{name}: velocities {v:e} of the fastest apart"
    );
    assert!(
        s < STRESS_TOL,
        "{name}: stresses {s:e} of the largest apart"
    );
}

#[test]
fn the_fast_step_is_the_reference_step_with_the_shipped_card() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let card = MaterialCard::load(&root.join("assets/materials/sand_mc30.toml")).unwrap();
    check("Mohr-Coulomb", Material::from_card(&card));
}

#[test]
fn the_fast_step_is_the_reference_step_with_drucker_prager() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let card = MaterialCard::load(&root.join("assets/materials/sand_mc30.toml")).unwrap();
    let mut m = Material::from_card(&card);
    m = Material::new(
        m.density_kgm3(),
        m.elastic().clone(),
        Surface::matched_drucker_prager(30.0, 0.0),
        m.dilatancy_angle_deg(),
    );
    check("Drucker-Prager", m);
}

/// The demo's fitted card (`sandhom demo`, 300 spheres: its elasticity curves and density;
/// `tests/fixtures/demo_fitted_card.toml`) with `surface`.
fn fitted(surface: Surface) -> Material {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let card = MaterialCard::load(&root.join("tests/fixtures/demo_fitted_card.toml")).unwrap();
    Material::new(
        card.density_kgm3,
        Elastic::from_card(&card.elasticity),
        surface,
        0.0,
    )
}

#[test]
fn the_fast_step_is_the_reference_step_with_fitted_mohr_coulomb() {
    check(
        "fitted Mohr-Coulomb",
        fitted(Surface::MohrCoulomb {
            friction_angle_deg: 24.95,
            cohesion_pa: 0.0,
        }),
    );
}

#[test]
fn the_fast_step_is_the_reference_step_with_fitted_f() {
    for exponent in [1.0, 0.8] {
        check(
            &format!("fitted F, b = {exponent}"),
            fitted(Surface::NonlinearMc {
                a: 0.465,
                tension_pa: 0.0,
                exponent,
            }),
        );
    }
}

#[test]
fn the_fast_step_is_the_reference_step_with_fitted_drucker_prager() {
    check(
        "fitted Drucker-Prager",
        fitted(Surface::DruckerPrager {
            slope: 0.98,
            cohesion_pa: 0.0,
        }),
    );
}
