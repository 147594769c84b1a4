//! Yield-surface fits, the surfaces' geometry, elasticity tables and the material card.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sandhom::fit::elasticity::{monotone_table, power_law};
use sandhom::fit::yield_surface::{Model, fit};
use sandhom::material::{CardError, Curve, MaterialCard, Principal, Surface};

fn gauss(rng: &mut impl Rng) -> f64 {
    let (u, v): (f64, f64) = (rng.random(), rng.random());
    (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// Points on `s` at the given pressures and Lode angles, `repeats` times, with Gaussian noise
/// of `noise_pa` on each principal stress.
fn synthetic(s: &Surface, repeats: usize, noise_pa: f64, seed: u64) -> Vec<Principal> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for _ in 0..repeats {
        for p in [5e4, 1e5, 2e5] {
            for lode in [-30.0, -15.0, 0.0, 15.0, 30.0] {
                let rho = s.deviatoric_radius(p, lode).unwrap();
                let on = Principal::from_pq_lode(p, rho * 1.5f64.sqrt(), lode);
                assert!(s.value(on).abs() < 1e-6 * p, "built on the surface");
                out.push(Principal::sorted([
                    on.s1 + noise_pa * gauss(&mut rng),
                    on.s2 + noise_pa * gauss(&mut rng),
                    on.s3 + noise_pa * gauss(&mut rng),
                ]));
            }
        }
    }
    out
}

fn within(f: &sandhom::fit::Fit, name: &str, truth: f64) -> f64 {
    let e = f.parameters.iter().find(|p| p.name == name).unwrap();
    println!("{name}: {} in {:?} (true {truth})", e.value, e.ci95);
    assert!(
        e.ci95[0] <= truth && truth <= e.ci95[1],
        "{name} = {truth} outside its interval {:?} (estimate {})",
        e.ci95,
        e.value
    );
    e.ci95[1] - e.ci95[0]
}

#[test]
fn mohr_coulomb_parameters_are_recovered_and_their_intervals_shrink_with_more_points() {
    let truth = Surface::MohrCoulomb {
        friction_angle_deg: 30.0,
        cohesion_pa: 5e3,
    };
    let few = fit(Model::MohrCoulomb, &synthetic(&truth, 1, 2e3, 1), 300, 7).unwrap();
    let many = fit(Model::MohrCoulomb, &synthetic(&truth, 6, 2e3, 2), 300, 7).unwrap();
    let (w_phi_few, w_c_few) = (
        within(&few, "friction_angle_deg", 30.0),
        within(&few, "cohesion_pa", 5e3),
    );
    let (w_phi_many, w_c_many) = (
        within(&many, "friction_angle_deg", 30.0),
        within(&many, "cohesion_pa", 5e3),
    );
    assert!(w_phi_many < 0.7 * w_phi_few, "{w_phi_many} vs {w_phi_few}");
    assert!(w_c_many < 0.7 * w_c_few, "{w_c_many} vs {w_c_few}");
    assert!(many.quality.r_squared > 0.99, "{:?}", many.quality);
    // The residual is the noise: RMS of the normalised distance near sqrt(2/3)·... of 2 kPa.
    assert!(
        many.quality.rms_pa > 0.5e3 && many.quality.rms_pa < 3e3,
        "{:?}",
        many.quality
    );
}

#[test]
fn nonlinear_mc_parameters_are_recovered_within_their_intervals() {
    let truth = Surface::NonlinearMc {
        a: 19.4,
        tension_pa: 2e4,
        exponent: 0.7,
    };
    let points = synthetic(&truth, 4, 1e3, 3);
    let f = fit(Model::NonlinearMc, &points, 200, 9).unwrap();
    within(&f, "exponent", 0.7);
    within(&f, "tension_pa", 2e4);
    within(&f, "a", 19.4);
    // On curved data the F surface beats the straight Mohr–Coulomb by AIC.
    let mc = fit(Model::MohrCoulomb, &points, 0, 9).unwrap();
    println!("AIC F {} MC {}", f.quality.aic, mc.quality.aic);
    assert!(f.quality.aic < mc.quality.aic - 10.0);
}

#[test]
fn the_mohr_coulomb_section_has_the_extension_to_compression_ratio_of_theory() {
    for (phi, c) in [(20.0, 0.0), (35.0, 1e4), (50.0, 3e4)] {
        let s = Surface::MohrCoulomb {
            friction_angle_deg: phi,
            cohesion_pa: c,
        };
        let comp = s.deviatoric_radius(1e5, -30.0).unwrap();
        let ext = s.deviatoric_radius(1e5, 30.0).unwrap();
        let sn = f64::to_radians(phi).sin();
        let theory = (3.0 - sn) / (3.0 + sn);
        assert!(
            (ext / comp - theory).abs() < 1e-9,
            "phi {phi}: {} vs {theory}",
            ext / comp
        );
        // Drucker–Prager matched on compression: the same compression radius, a circle.
        let dp = Surface::matched_drucker_prager(phi, c);
        let dc = dp.deviatoric_radius(1e5, -30.0).unwrap();
        let de = dp.deviatoric_radius(1e5, 30.0).unwrap();
        assert!((dc / comp - 1.0).abs() < 1e-9 && (de / dc - 1.0).abs() < 1e-9);
    }
}

#[test]
fn lode_angles_of_principal_states_agree_with_the_dem_invariants() {
    for lode in [-30.0, -20.0, 0.0, 12.0, 30.0] {
        let s = Principal::from_pq_lode(1e5, 4e4, lode);
        // Tension-positive diagonal stress with these compression-positive values.
        let sigma = glam::DMat3::from_diagonal(glam::DVec3::new(-s.s1, -s.s2, -s.s3));
        let inv = sandhom::dem::invariants(sigma);
        assert!((inv.p_pa - 1e5).abs() < 1e-6 && (inv.q_pa - 4e4).abs() < 1e-6);
        assert!(
            (inv.lode_deg - lode).abs() < 1e-9,
            "{} vs {lode}",
            inv.lode_deg
        );
    }
}

#[test]
fn the_f_surface_is_mohr_coulomb_at_b_one_signs_right_and_its_gradient_matches() {
    // b = 1: τ = A (σ + T) is the line of friction angle atan(A) and cohesion A T.
    let (a, t) = (0.6, 2e4);
    let f = Surface::NonlinearMc {
        a,
        tension_pa: t,
        exponent: 1.0,
    };
    let phi = a.atan().to_degrees();
    let mc = Surface::MohrCoulomb {
        friction_angle_deg: phi,
        cohesion_pa: a * t,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let s = Principal::sorted([
            rng.random_range(-1e4..3e5),
            rng.random_range(-1e4..3e5),
            rng.random_range(-1e4..3e5),
        ]);
        // Both vanish on the same surface: equal distances near it, same sign everywhere.
        let (df, dm) = (f.distance(s), mc.distance(s));
        assert!(
            df.signum() == dm.signum() || dm.abs() < 1e-6 * 3e5,
            "{s:?}: {df} {dm}"
        );
        if dm.abs() < 1e4 && s.s1 + s.s3 > -2.0 * t {
            assert!(
                (df - dm).abs() < 1e-3 * (1.0 + dm.abs()),
                "{s:?}: {df} vs {dm}"
            );
        }
    }
    // Curved (b < 1): inside < 0 = on < outside, and the gradient matches differences.
    for b in [0.5, 0.7, 0.9] {
        let f = Surface::NonlinearMc {
            a: 20.0,
            tension_pa: 1e4,
            exponent: b,
        };
        for p in [-5e3, 3e4, 1e5, 4e5] {
            for lode in [-30.0, 0.0, 30.0] {
                let Some(rho) = f.deviatoric_radius(p, lode) else {
                    continue;
                };
                let state = |r: f64| Principal::from_pq_lode(p, r * 1.5f64.sqrt(), lode);
                assert!(f.value(state(0.5 * rho)) < 0.0, "inside");
                assert!(f.value(state(rho)).abs() < 1e-6 * (1.0 + rho), "on");
                assert!(f.value(state(1.5 * rho)) > 0.0, "outside");
                for r in [0.5 * rho, rho, 1.5 * rho] {
                    let s = state(r);
                    let (_, g) = f.value_and_gradient(s);
                    let h = 1e-3 * (1.0 + p.abs());
                    let fd1 = (f.value(Principal { s1: s.s1 + h, ..s })
                        - f.value(Principal { s1: s.s1 - h, ..s }))
                        / (2.0 * h);
                    let fd3 = (f.value(Principal { s3: s.s3 + h, ..s })
                        - f.value(Principal { s3: s.s3 - h, ..s }))
                        / (2.0 * h);
                    assert!(
                        (g[0] - fd1).abs() < 1e-4 && (g[2] - fd3).abs() < 1e-4,
                        "b {b} p {p} lode {lode}: {g:?} vs ({fd1}, {fd3})"
                    );
                }
            }
        }
        // Beyond the apex (isotropic tension past T) every state is outside.
        assert!(f.value(Principal::from_pq_lode(-2e4, 0.0, 0.0)) > 0.0);
    }
}

#[test]
fn monotone_tables_and_power_laws() {
    // Noisy increasing data become a non-decreasing table held at its ends.
    let rows: Vec<(f64, f64)> = (0..60)
        .map(|i| {
            let e = i as f64 * 1e-4;
            (
                e,
                1e7 * (1.0 + 50.0 * e) + if i % 2 == 0 { 3e5 } else { -3e5 },
            )
        })
        .collect();
    let c = monotone_table(&rows, 10, true);
    assert!(c.modulus_pa.windows(2).all(|w| w[1] >= w[0]), "{c:?}");
    assert_eq!(c.at(-1.0), c.modulus_pa[0]);
    assert_eq!(c.at(1.0), *c.modulus_pa.last().unwrap());
    let down = monotone_table(
        &rows.iter().map(|(e, m)| (*e, 2e7 - m)).collect::<Vec<_>>(),
        10,
        false,
    );
    assert!(down.modulus_pa.windows(2).all(|w| w[1] <= w[0]), "{down:?}");
    // The integral of a constant table is modulus x strain.
    let k = Curve {
        strain: vec![0.0, 1.0],
        modulus_pa: vec![2e6, 2e6],
    };
    assert!((k.integral(0.01) - 2e4).abs() < 1e-6 && (k.integral(-0.01) + 2e4).abs() < 1e-6);
    // A Hertzian B ~ p^(1/3) is recovered.
    let rows: Vec<(f64, f64)> = [2e4, 5e4, 1e5, 2e5, 4e5]
        .iter()
        .map(|p| (*p, 3e7 * (p / 1e5f64).powf(1.0 / 3.0)))
        .collect();
    let law = power_law(&rows).unwrap();
    assert!((law.exponent - 1.0 / 3.0).abs() < 1e-9, "{law:?}");
    assert!(
        power_law(&[(1e5, 1e7), (1e5, 1.1e7)])
            .unwrap()
            .r_squared
            .is_none()
    );
}

const SAND: &str = include_str!("../../assets/materials/sand_mc30.toml");

#[test]
fn a_card_round_trips_and_bad_cards_are_named() {
    let card = MaterialCard::parse(Path::new("sand_mc30.toml"), SAND).unwrap();
    assert_eq!(card.schema_version, 1);
    let again = MaterialCard::parse(Path::new("again.toml"), &card.to_toml()).unwrap();
    assert_eq!(card, again, "TOML round trip");
    // A fitted card with curves, intervals and provenance also round-trips.
    let mut full = card.clone();
    full.elasticity.bulk_modulus_pa = None;
    full.elasticity.shear_modulus_pa = None;
    full.elasticity.bulk_curve = Some(Curve {
        strain: vec![0.001, 0.01],
        modulus_pa: vec![1e7, 2e7],
    });
    full.elasticity.shear_curve = Some(Curve {
        strain: vec![0.0, 0.01],
        modulus_pa: vec![1e7, 5e6],
    });
    let again = MaterialCard::parse(Path::new("full.toml"), &full.to_toml()).unwrap();
    assert_eq!(full, again);

    let bad = |text: &str| match MaterialCard::parse(Path::new("bad.toml"), text) {
        Err(e @ (CardError::Parse { .. } | CardError::Invalid { .. })) => e.to_string(),
        other => panic!("expected an error, got {other:?}"),
    };
    let e = bad(&SAND.replace("cohesion_pa", "cohesion_kpa"));
    assert!(e.contains("bad.toml") && e.contains("cohesion_kpa"), "{e}");
    let e = bad(&SAND.replace("density_kgm3 = 1600.0\n", ""));
    assert!(e.contains("density_kgm3"), "{e}");
    let e = bad(&SAND.replace("schema_version = 1", "schema_version = 7"));
    assert!(e.contains("schema_version 7"), "{e}");
    let e = bad(&SAND.replace("friction_angle_deg = 30.0", "friction_angle_deg = 130.0"));
    assert!(e.contains("friction_angle_deg"), "{e}");
    let e = bad(&SAND.replace("model = \"mohr_coulomb\"", "model = \"nonlinear_mc\""));
    assert!(e.contains("[yield.nonlinear_mc]"), "{e}");
}

#[test]
fn cohesion_and_tension_are_kept_only_where_the_data_show_them() {
    use sandhom::fit::yield_surface::{fit_with, nested};
    let choice = |truth: &Surface, model: Model, seed: u64| {
        // F's three parameters need more points to be told apart (as in the test above).
        let (repeats, noise) = match model {
            Model::NonlinearMc => (4, 1e3),
            _ => (2, 2e3),
        };
        let points = synthetic(truth, repeats, noise, seed);
        let free = fit_with(model, &points, 100, 1, false).unwrap();
        let zero = fit_with(model, &points, 100, 1, true).unwrap();
        let n = nested(&free, &zero);
        println!("{model:?} on {truth:?}: {n:?}");
        (n, free, zero)
    };
    // Cohesionless sand: the zero intercept is kept, and its fit has no such parameter.
    let sand = Surface::MohrCoulomb {
        friction_angle_deg: 30.0,
        cohesion_pa: 0.0,
    };
    for seed in [11, 12, 13] {
        let (n, _, zero) = choice(&sand, Model::MohrCoulomb, seed);
        assert!(!n.free_kept, "seed {seed}: {n:?}");
        assert!(zero.parameters.iter().all(|p| p.name != "cohesion_pa"));
        assert_eq!(zero.quality.parameters, 1);
        within(&zero, "friction_angle_deg", 30.0);
    }
    // A real cohesion of 20 kPa (points at 50-200 kPa, 2 kPa noise) is kept, inside its
    // interval.
    let cohesive = Surface::MohrCoulomb {
        friction_angle_deg: 30.0,
        cohesion_pa: 2e4,
    };
    let (n, free, _) = choice(&cohesive, Model::MohrCoulomb, 14);
    assert!(n.free_kept && n.statistic > 10.0 * n.critical, "{n:?}");
    within(&free, "cohesion_pa", 2e4);
    // F: a tension of 20 kPa is kept, none is not invented.
    let f = |t: f64| Surface::NonlinearMc {
        a: 19.4,
        tension_pa: t,
        exponent: 0.7,
    };
    let (n, free, _) = choice(&f(2e4), Model::NonlinearMc, 15);
    assert!(n.free_kept, "{n:?}");
    within(&free, "tension_pa", 2e4);
    let (n, _, _) = choice(&f(0.0), Model::NonlinearMc, 16);
    assert!(!n.free_kept, "{n:?}");
    // A negative cohesion is not a surface: the free fit stops at zero.
    let (_, free, _) = choice(&sand, Model::MohrCoulomb, 17);
    let c = free
        .parameters
        .iter()
        .find(|p| p.name == "cohesion_pa")
        .unwrap();
    assert!(c.value >= 0.0 && c.ci95[0] >= 0.0, "{c:?}");
}

/// `sandhom fit` on cohesionless and on cohesive synthetic points: the card's cohesion, the
/// nested choice and the points' pressure range recorded in the card.
#[test]
fn the_card_holds_the_nested_choice_and_the_pressure_range() {
    let dir = crate::common::scratch("fit", "nested");
    for (c, kept) in [(0.0, "zero"), (2e4, "free")] {
        let truth = Surface::MohrCoulomb {
            friction_angle_deg: 30.0,
            cohesion_pa: c,
        };
        let points = synthetic(&truth, 2, 2e3, 21);
        let rows: Vec<_> = points.iter().map(|p| (p.p(), [p.s1, p.s2, p.s3])).collect();
        let sweep = dir.join(format!("c{c}"));
        crate::common::sweep_files(&sweep, &rows);
        let card_path = sweep.join("card.toml");
        let o = crate::common::sandhom(&[
            "fit",
            sweep.to_str().unwrap(),
            "--out",
            card_path.to_str().unwrap(),
            "--model",
            "mohr_coulomb",
            "--resamples",
            "50",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let card = MaterialCard::load(&card_path).unwrap();
        let mc = card.yield_surface.mohr_coulomb.unwrap();
        let fit = card.fit.unwrap();
        let choice = fit
            .nested
            .iter()
            .find(|n| n.model == "mohr_coulomb")
            .unwrap();
        assert_eq!(choice.kept, kept, "c = {c}: {choice:?}");
        if c == 0.0 {
            assert_eq!(mc.cohesion_pa, 0.0);
        } else {
            assert!((mc.cohesion_pa / c - 1.0).abs() < 0.3, "{}", mc.cohesion_pa);
        }
        let ps: Vec<f64> = points.iter().map(|p| p.p()).collect();
        let range = fit.pressure_range_pa.unwrap();
        assert_eq!(range[0], ps.iter().copied().fold(f64::INFINITY, f64::min));
        assert_eq!(range[1], ps.iter().copied().fold(0.0, f64::max));
        if c > 0.0 {
            continue;
        }
        // The column lives below 10 kPa, the card was fitted at 50-200 kPa: the run says so.
        let out = sweep.join("column");
        let args = crate::common::column(
            card_path.to_str().unwrap(),
            out.to_str().unwrap(),
            &["--set", "end_time_s=0.02", "--frames", "0"],
        );
        let o = crate::common::sandhom(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(
            err.contains("warning:") && err.contains("extrapolates"),
            "{err}"
        );
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        let r = &summary["card_pressure_range"];
        assert!(r["share_below"].as_f64().unwrap() > 0.99, "{r}");
        assert_eq!(r["share_above"].as_f64().unwrap(), 0.0, "{r}");
        assert!(r["particle_steps_sampled"].as_u64().unwrap() > 0, "{r}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Points of triaxial compression on a cohesionless Mohr–Coulomb surface, half measured
/// precisely and half loosely: each deviator scaled by `1 + z se / sin φ` at its p (the
/// uncertainty a test's standard error of sin φ states), with the standard errors.
fn uneven_points(seed: u64) -> (Vec<Principal>, Vec<Option<f64>>) {
    let truth = Surface::MohrCoulomb {
        friction_angle_deg: 30.0,
        cohesion_pa: 0.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut points, mut errors) = (Vec::new(), Vec::new());
    for k in 0..16 {
        let p = [5e4, 1e5, 1.5e5, 2e5][k % 4];
        let se = if k % 2 == 0 { 0.002 } else { 0.04 };
        let rho = truth.deviatoric_radius(p, -30.0).unwrap();
        let on = Principal::from_pq_lode(p, rho * 1.5f64.sqrt(), -30.0);
        let f = 1.0 + gauss(&mut rng) * se / 0.5;
        points.push(Principal::sorted([
            p + (on.s1 - p) * f,
            p + (on.s2 - p) * f,
            p + (on.s3 - p) * f,
        ]));
        errors.push(Some(se));
    }
    (points, errors)
}

/// Weighted by their standard errors, the fit follows the precise points: over 20 data sets
/// its friction angle's mean squared error is under half the unweighted fit's. The weights
/// are relative, so the same errors four times larger give the same estimate, and the
/// bootstrap, which draws each point within its error, a wider interval.
#[test]
fn points_weighted_by_their_standard_errors_fit_better_and_widen_the_intervals() {
    use sandhom::fit::yield_surface::{fit_uncertain, fit_with};
    let angle = |f: &sandhom::fit::Fit| {
        f.parameters
            .iter()
            .find(|p| p.name == "friction_angle_deg")
            .unwrap()
            .clone()
    };
    let (mut weighted, mut plain) = (0.0, 0.0);
    for seed in 0..20 {
        let (points, errors) = uneven_points(seed);
        let w = fit_uncertain(Model::MohrCoulomb, &points, &errors, 0, 1, true).unwrap();
        let u = fit_with(Model::MohrCoulomb, &points, 0, 1, true).unwrap();
        weighted += (angle(&w).value - 30.0).powi(2) / 20.0;
        plain += (angle(&u).value - 30.0).powi(2) / 20.0;
    }
    println!("mean squared error of phi: weighted {weighted:.4}, unweighted {plain:.4} deg^2");
    assert!(weighted < 0.5 * plain, "{weighted} against {plain}");

    let (points, errors) = uneven_points(99);
    let larger: Vec<Option<f64>> = errors.iter().map(|e| e.map(|v| 4.0 * v)).collect();
    let a = angle(&fit_uncertain(Model::MohrCoulomb, &points, &errors, 200, 3, true).unwrap());
    let b = angle(&fit_uncertain(Model::MohrCoulomb, &points, &larger, 200, 3, true).unwrap());
    println!(
        "phi {} in {:?}; errors x4: {} in {:?}",
        a.value, a.ci95, b.value, b.ci95
    );
    assert_eq!(a.value, b.value);
    assert!(
        b.ci95[1] - b.ci95[0] > 1.5 * (a.ci95[1] - a.ci95[0]),
        "{:?} against {:?}",
        b.ci95,
        a.ci95
    );
}

/// The standard-error columns of yield_points.csv reach `sandhom fit`: the card counts the
/// points it weighted, and without the columns it weights none.
#[test]
fn the_uncertainty_columns_reach_the_card() {
    let dir = crate::common::scratch("fit", "uncertain");
    let (points, errors) = uneven_points(5);
    let rows: Vec<_> = points.iter().map(|p| (p.p(), [p.s1, p.s2, p.s3])).collect();
    for with_errors in [false, true] {
        let sweep = dir.join(format!("errors_{with_errors}"));
        crate::common::sweep_files(&sweep, &rows);
        if with_errors {
            // The same rows with the three later columns: seed, the standard errors.
            let path = sweep.join("yield_points.csv");
            let text = std::fs::read_to_string(&path).unwrap();
            let mut lines = text.lines();
            let mut out = lines.next().unwrap().to_owned()
                + ",seed,sin_phi_standard_error,solid_fraction_standard_error\n";
            for (line, e) in lines.zip(&errors) {
                out += &format!("{line},1,{},0.001\n", e.unwrap());
            }
            std::fs::write(&path, out).unwrap();
        }
        let card_path = sweep.join("card.toml");
        let o = crate::common::sandhom(&[
            "fit",
            sweep.to_str().unwrap(),
            "--out",
            card_path.to_str().unwrap(),
            "--resamples",
            "50",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let fit = MaterialCard::load(&card_path).unwrap().fit.unwrap();
        let expected = if with_errors { points.len() } else { 0 };
        assert_eq!(fit.weighted_points, expected);
    }
    std::fs::remove_dir_all(dir).unwrap();
}
