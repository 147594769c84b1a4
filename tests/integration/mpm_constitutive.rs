//! The MPM's return mapping and Hencky elasticity, checked against their definitions.

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sandhom::material::Curve;
use sandhom::material::{Principal, Surface};
use sandhom::mpm::constitutive::return_map::{Case, return_map, return_sorted};
use sandhom::mpm::constitutive::{Elastic, Material, update};

const B: f64 = 2e7;
const MU: f64 = 1e7;

fn material(surface: Surface, psi: f64) -> Material {
    Material::new(
        1600.0,
        Elastic::Constant {
            bulk_pa: B,
            shear_pa: MU,
        },
        surface,
        psi,
    )
}

/// ½ Δs · D⁻¹ Δs for the isotropic stiffness.
fn energy_norm(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let tr = d[0] + d[1] + d[2];
    let dev = d.map(|x| x - tr / 3.0);
    0.5 * (tr * tr / (9.0 * B) + (dev[0] * dev[0] + dev[1] * dev[1] + dev[2] * dev[2]) / (2.0 * MU))
}

/// The closest point of the surface to `s_tr` in the energy norm, by search over the
/// surface parametrised by p and the Lode angle (plus the apex), refined locally.
fn brute_force(surface: &Surface, s_tr: [f64; 3], p_lo: f64, p_hi: f64) -> ([f64; 3], f64) {
    let on = |p: f64, lode: f64| -> Option<[f64; 3]> {
        let rho = surface.deviatoric_radius(p, lode)?;
        let s = Principal::from_pq_lode(p, rho * 1.5f64.sqrt(), lode);
        Some([s.s1, s.s2, s.s3])
    };
    let mut best = (s_tr, f64::INFINITY, 0.0, 0.0);
    if let Some(a) = sandhom::mpm::constitutive::return_map::apex_pressure(surface) {
        let s = [a, a, a];
        best = (s, energy_norm(s, s_tr), a, 0.0);
    }
    for i in 0..=400 {
        let p = p_lo + (p_hi - p_lo) * i as f64 / 400.0;
        for j in 0..=60 {
            let lode = -30.0 + j as f64;
            if let Some(s) = on(p, lode) {
                let e = energy_norm(s, s_tr);
                if e < best.1 {
                    best = (s, e, p, lode);
                }
            }
        }
    }
    // Local refinement by shrinking pattern search.
    let (mut p, mut lode) = (best.2, best.3);
    let (mut hp, mut hl) = ((p_hi - p_lo) / 400.0, 1.0);
    for _ in 0..200 {
        let mut moved = false;
        for (dp, dl) in [(hp, 0.0), (-hp, 0.0), (0.0, hl), (0.0, -hl)] {
            let (np, nl) = (p + dp, (lode + dl).clamp(-30.0, 30.0));
            if let Some(s) = on(np, nl) {
                let e = energy_norm(s, s_tr);
                if e < best.1 {
                    best = (s, e, np, nl);
                    p = np;
                    lode = nl;
                    moved = true;
                }
            }
        }
        if !moved {
            hp *= 0.5;
            hl *= 0.5;
        }
    }
    (best.0, best.1)
}

fn sorted_trial(rng: &mut ChaCha8Rng, scale: f64) -> [f64; 3] {
    let mut s = [
        rng.random_range(-0.6..1.0) * scale,
        rng.random_range(-0.6..1.0) * scale,
        rng.random_range(-0.6..1.0) * scale,
    ];
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

#[test]
fn mohr_coulomb_returns_land_on_the_surface_and_associated_ones_are_closest_points() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (phi, c) in [(30.0, 0.0), (35.0, 2e4), (45.0, 5e4)] {
        let surface = Surface::MohrCoulomb {
            friction_angle_deg: phi,
            cohesion_pa: c,
        };
        let mut cases: HashMap<Case, usize> = HashMap::new();
        for _ in 0..400 {
            let s_tr = sorted_trial(&mut rng, 2e5);
            let f_tr = surface.value(Principal {
                s1: s_tr[0],
                s2: s_tr[1],
                s3: s_tr[2],
            });
            let (s, case) = if f_tr <= 0.0 {
                (s_tr, Case::Elastic)
            } else {
                return_sorted(&surface, phi, B, MU, s_tr)
            };
            *cases.entry(case).or_default() += 1;
            let f = surface.value(Principal {
                s1: s[0],
                s2: s[1],
                s3: s[2],
            });
            if case == Case::Elastic {
                continue;
            }
            assert!(
                f.abs() < 1e-6 * 2e5,
                "{case:?}: f = {f} at {s:?} from {s_tr:?}"
            );
            assert!(s[0] >= s[1] - 1e-6 && s[1] >= s[2] - 1e-6, "{s:?}");
            // Associated flow: the closest point in the energy norm.
            let (_, e_best) = brute_force(&surface, s_tr, -1.5e5, 4e5);
            let e_alg = energy_norm(s, s_tr);
            assert!(
                e_alg <= e_best * (1.0 + 1e-4) + 1e-12,
                "phi {phi} c {c} {case:?}: return {s:?} (energy {e_alg:e}) is not the closest point (brute force {e_best:e}) to {s_tr:?}"
            );
        }
        println!("phi {phi} c {c}: {cases:?}");
        for case in [
            Case::Elastic,
            Case::Plane,
            Case::EdgeCompression,
            Case::EdgeExtension,
            Case::Apex,
        ] {
            assert!(
                cases.get(&case).copied().unwrap_or(0) > 0,
                "{case:?} never taken: {cases:?}"
            );
        }
    }
}

#[test]
fn non_dilatant_flow_keeps_the_volume_away_from_the_apex() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let surfaces = [
        Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: 1e4,
        },
        Surface::matched_drucker_prager(30.0, 1e4),
        Surface::NonlinearMc {
            a: 20.0,
            tension_pa: 1e4,
            exponent: 0.7,
        },
    ];
    for surface in surfaces {
        let m = material(surface, 0.0);
        let mut plastic = 0;
        for _ in 0..500 {
            let eps = [
                rng.random_range(-0.012..0.004),
                rng.random_range(-0.012..0.004),
                rng.random_range(-0.012..0.004),
            ];
            let r = return_map(&m, eps);
            let f = surface.value(Principal::sorted(r.stress_pa.map(|x| -x)));
            assert!(f < 1e-6 * 2e5, "{surface:?} {:?}: f = {f}", r.case);
            if r.case == Case::Elastic {
                assert_eq!(r.strain, eps);
                continue;
            }
            assert!(
                r.dissipation_jm3 >= -1e-9,
                "{surface:?} {:?}: dissipation {} from {eps:?} to {:?} stress {:?}",
                r.case,
                r.dissipation_jm3,
                r.strain,
                r.stress_pa
            );
            if r.case != Case::Apex {
                plastic += 1;
                let (a, b) = (eps.iter().sum::<f64>(), r.strain.iter().sum::<f64>());
                assert!(
                    (a - b).abs() < 1e-12,
                    "{surface:?} {:?}: volume {a} -> {b}",
                    r.case
                );
            }
        }
        assert!(plastic > 50, "{surface:?}: only {plastic} plastic returns");
    }
}

#[test]
fn nonlinear_f_returns_reach_the_surface_on_every_branch() {
    let surface = Surface::NonlinearMc {
        a: 20.0,
        tension_pa: 1e4,
        exponent: 0.7,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut cases: HashMap<Case, usize> = HashMap::new();
    for _ in 0..600 {
        let s_tr = sorted_trial(&mut rng, 2e5);
        let (s, case) = return_sorted(&surface, 0.0, B, MU, s_tr);
        if surface.value(Principal {
            s1: s_tr[0],
            s2: s_tr[1],
            s3: s_tr[2],
        }) <= 0.0
        {
            continue;
        }
        *cases.entry(case).or_default() += 1;
        let f = surface.value(Principal {
            s1: s[0],
            s2: s[1],
            s3: s[2],
        });
        assert!(
            f.abs() < 1e-5 * 2e5,
            "{case:?}: f = {f} at {s:?} from {s_tr:?}"
        );
    }
    println!("{cases:?}");
    for case in [
        Case::Plane,
        Case::EdgeCompression,
        Case::EdgeExtension,
        Case::Apex,
    ] {
        assert!(
            cases.get(&case).copied().unwrap_or(0) > 0,
            "{case:?}: {cases:?}"
        );
    }
}

/// A trial state barely outside the surface at an edge (s2 = s3 or s1 = s2, as a column at
/// rest has them by symmetry) returns to the edge, next to where it was, for Mohr–Coulomb
/// and F. The edge's Newton once judged convergence by its step relative to Δγ: at
/// Δγ ~ 1e-9 the steps round-off leaves stayed above it, and the state went to the apex,
/// losing all its stress (a particle of the fitted-card column at step 8).
#[test]
fn a_trial_barely_outside_at_an_edge_stays_at_the_edge() {
    let surfaces = [
        Surface::MohrCoulomb {
            friction_angle_deg: 25.0,
            cohesion_pa: 0.0,
        },
        // The same surface: τ = tan φ σ_n.
        Surface::NonlinearMc {
            a: 25f64.to_radians().tan(),
            tension_pa: 0.0,
            exponent: 1.0,
        },
    ];
    for surface in surfaces {
        let sin = 25f64.to_radians().sin();
        for excess in [1e-9, 1e-7, 1e-5] {
            for p in [1e2, 1e4, 1e6] {
                // Compression: s2 = s3 on the surface s3 = s1 (1 − sin φ)/(1 + sin φ), then s3
                // lowered by `excess` of itself; extension: s1 = s2.
                let ratio = (1.0 - sin) / (1.0 + sin) * (1.0 - excess);
                let (s1, s3) = (p, p * ratio);
                for (s_tr, case) in [
                    ([s1, s3, s3], Case::EdgeCompression),
                    ([s1, s1, s3], Case::EdgeExtension),
                ] {
                    let (s, got) = return_sorted(&surface, 0.0, B, MU, s_tr);
                    let moved = (0..3).fold(0f64, |a, i| a.max((s[i] - s_tr[i]).abs()));
                    assert_eq!(got, case, "{surface:?} {s_tr:?}: {s:?}");
                    assert!(moved <= 2.0 * excess * p, "{s_tr:?} -> {s:?} ({got:?})");
                }
            }
        }
    }
}

#[test]
fn cohesionless_sand_in_tension_keeps_no_stress() {
    let m = material(
        Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: 0.0,
        },
        0.0,
    );
    let r = return_map(&m, [0.01, 0.002, -0.001]);
    assert_eq!(r.case, Case::Apex);
    assert!(
        r.stress_pa.iter().all(|s| s.abs() < 1e-6),
        "{:?}",
        r.stress_pa
    );
    assert!(r.strain.iter().all(|e| e.abs() < 1e-12), "{:?}", r.strain);
}

#[test]
fn hencky_curves_invert_and_rotation_leaves_the_stress_frame_objective() {
    let e = Elastic::Curves {
        bulk: Curve {
            strain: vec![0.0, 0.01, 0.03],
            modulus_pa: vec![5e6, 2e7, 3e7],
        },
        shear: Curve {
            strain: vec![0.0, 0.02],
            modulus_pa: vec![1e7, 4e6],
        },
    };
    for strain in [
        [0.004, 0.001, -0.002],
        [0.02, 0.015, 0.01],
        [-0.002, 0.0, 0.003],
    ] {
        let s = e.stress(strain);
        let back = e.strain(s);
        for k in 0..3 {
            assert!(
                (back[k] - strain[k]).abs() < 1e-10,
                "{strain:?} -> {s:?} -> {back:?}"
            );
        }
    }
    // Objectivity: F_E = R F gives the same stress rotated, R τ Rᵀ.
    let m = material(
        Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: 0.0,
        },
        0.0,
    );
    let f = glam::DMat3::from_cols_array(&[
        0.99, 0.002, 0.001, 0.003, 0.995, -0.002, 0.0, 0.001, 0.985,
    ]);
    let r = glam::DMat3::from_axis_angle(glam::DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    let a = update(&m, f);
    let b = update(&m, r * f);
    let rotated = r * a.tau * r.transpose();
    let diff = sandhom::math::frobenius(b.tau - rotated) / sandhom::math::frobenius(a.tau);
    assert!(diff < 1e-9, "{diff:e}");
}
