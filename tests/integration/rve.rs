//! The RVE lab: preparation, the servo, loading paths, probes, dilatancy.

use crate::common;

use sandhom::dem::pack::dense_packing;
use sandhom::dem::{ContactModel, GrainKind, Integrator, Law, World};
use sandhom::grain::{Grain, RodShape};
use sandhom::rve::packing::PackingFile;
use sandhom::rve::prepare::{Compaction, QuasiStatic, compact};
use sandhom::rve::protocol::b_value;
use sandhom::rve::yield_point::{friction_angle_deg, yield_points};
use sandhom::rve::{LoadPath, Probes, Test};

fn sphere_kind() -> GrainKind {
    GrainKind::from_grain(&Grain::sphere(1e-3, 2650.0).unwrap())
}

fn linear(mu: f64) -> ContactModel {
    ContactModel::new(
        Law::Linear {
            kn_npm: 1e5,
            kt_npm: 3e4,
        },
        mu,
        0.5,
    )
    .expect("a valid contact model")
}

fn dense_spheres(count: usize, pressure_pa: f64, mu: f64) -> World {
    dense_packing(
        sphere_kind(),
        count,
        pressure_pa,
        linear(mu),
        Integrator::default(),
        2,
    )
    .unwrap()
}

fn test(path: LoadPath, max_strain: f64) -> Test {
    Test {
        path,
        pressure_pa: 1e5,
        inertial_number: 2.5e-4,
        max_strain,
        sample_steps: 500,
        probes: Probes::default(),
        steady_window: None,
    }
}

#[test]
fn servo_compaction_ends_quasi_static_and_the_packing_file_restores_it_exactly() {
    let kind = sphere_kind();
    let (cell, bodies) = sandhom::dem::pack::random_loose(&kind, 250, 0.3, 5).unwrap();
    let damped = Integrator {
        local_damping: 0.3,
        ..Integrator::default()
    };
    let mut w = World::new(cell, vec![kind.clone()], bodies, linear(0.3), damped).unwrap();
    let criteria = QuasiStatic::default();
    let c = Compaction {
        pressure_pa: 1e5,
        max_rate_per_s: 20.0,
        response_steps: 200.0,
        criteria,
        max_steps: 1_000_000,
    };
    let report = compact(&mut w, &c, |_| {}).unwrap();
    println!("{report:?}");
    for s in report.normal_stress_pa {
        assert!((s / 1e5 - 1.0).abs() < 0.01, "normal stress {s}");
    }
    assert!(report.unbalanced_force_ratio < criteria.max_unbalanced);
    assert!(report.kinetic_over_elastic < criteria.max_kinetic_over_elastic);
    assert!(report.settled(1e5));
    // Compacted with friction: the tangential springs are loaded and must survive the file.
    let springs = w
        .contact_histories()
        .iter()
        .flat_map(|c| c.points.iter())
        .filter(|(_, t)| t.length() > 0.0)
        .count();
    assert!(springs > 100, "only {springs} loaded tangential springs");
    let saved = PackingFile::capture(&w, serde_json::json!({"test": 1}), report);
    let path = std::env::temp_dir().join(format!("sandhom-packing-{}.json", std::process::id()));
    saved.save(&path).unwrap();
    let loaded = PackingFile::load(&path).unwrap();
    assert!(loaded == saved, "the file round-trips exactly");
    assert!(
        loaded
            .check_provenance(&path, &serde_json::json!({"test": 2}))
            .is_err()
    );
    let mut a = saved
        .world(vec![kind.clone()], linear(0.3), Integrator::default())
        .unwrap();
    let mut b = loaded
        .world(vec![kind], linear(0.3), Integrator::default())
        .unwrap();
    // The restored world carries the springs: its stored energy is the compacted one, and its
    // stress too, but for the dashpots, evaluated from the saved velocities rather than the
    // half-step ones of the last step (and sliding springs are capped by μ times that force).
    let (ea, ew) = (a.elastic_energy(), w.elastic_energy());
    println!("restored elastic energy differs by {:e}", (ea - ew) / ew);
    assert!(
        ((ea - ew) / ew).abs() < 1e-6,
        "restored elastic energy {ea:e} J, compacted {ew:e} J"
    );
    let (sa, sw) = (a.stress(), w.stress());
    let rel = sandhom::math::frobenius(sa - sw) / sandhom::math::frobenius(sw);
    println!("restored stress differs by {rel:e} (dashpots)");
    assert!(rel < 1e-3, "restored stress differs by {rel:e}");
    let l = glam::DMat3::from_diagonal(glam::DVec3::new(0.0, 0.0, -1.0));
    a.set_velocity_gradient(l);
    b.set_velocity_gradient(l);
    a.run(300).unwrap();
    b.run(300).unwrap();
    assert_eq!(
        a.stress(),
        b.stress(),
        "saved and loaded runs are bit-identical"
    );
    // A file of another version is refused with a clear error.
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replacen("\"version\": 1", "\"version\": 99", 1)).unwrap();
    let err = PackingFile::load(&path).unwrap_err().to_string();
    assert!(err.contains("version 99"), "{err}");
    std::fs::remove_file(path).unwrap();
}

#[test]
fn triaxial_servo_holds_the_lateral_stress_within_one_percent() {
    let p0 = 1e5;
    let mut w = dense_spheres(300, p0, 0.5);
    let record = test(LoadPath::Triaxial { extension: false }, 0.03)
        .run(&mut w, |_, _| {})
        .unwrap();
    let mut worst = 0.0f64;
    let mut q_over_p = 0.0f64;
    for s in &record.samples {
        if s.strain < 0.005 {
            continue; // the servo's transient
        }
        let m = &s.m;
        for s in [m.stress_pa.x_axis.x, m.stress_pa.y_axis.y] {
            worst = worst.max((s + p0).abs() / p0);
        }
        // The shear stresses are servo-held at zero too.
        for s in [
            m.stress_pa.y_axis.x,
            m.stress_pa.z_axis.x,
            m.stress_pa.z_axis.y,
        ] {
            worst = worst.max(s.abs() / p0);
        }
        q_over_p = q_over_p.max(m.invariants.q_pa / m.invariants.p_pa);
    }
    println!(
        "worst lateral error {:.3}%, peak q/p {q_over_p:.3}, {} samples",
        100.0 * worst,
        record.samples.len()
    );
    assert!(worst < 0.01, "lateral stress off by {:.2}%", 100.0 * worst);
    assert!(
        q_over_p > 0.3,
        "frictional spheres carry deviatoric stress: q/p {q_over_p}"
    );
}

#[test]
fn true_triaxial_holds_p_and_the_b_value_and_simple_shear_the_normal_stress() {
    let p0 = 1e5;
    let base = dense_spheres(300, p0, 0.5);
    for lode in [-30.0, 0.0, 30.0] {
        let mut w = base.clone();
        let record = test(
            LoadPath::TrueTriaxial {
                lode_deg: lode,
                confined: false,
            },
            0.04,
        )
        .run(&mut w, |_, _| {})
        .unwrap();
        let b = b_value(lode);
        let (mut worst_p, mut worst_axis, mut sum_axis, mut sum_b, mut n) =
            (0.0f64, 0.0f64, 0.0, 0.0, 0.0);
        for s in record.samples.iter().filter(|s| s.strain > 0.01) {
            let sg = s.m.stress_pa;
            let (sx, sy, sz) = (-sg.x_axis.x, -sg.y_axis.y, -sg.z_axis.z);
            worst_p = worst_p.max((s.m.invariants.p_pa / p0 - 1.0).abs());
            // The servo's own targets from the current axial stress.
            let (tx, ty) = if b <= 0.5 {
                let s3 = (3.0 * p0 - (1.0 + b) * sz) / (2.0 - b);
                (3.0 * p0 - sz - s3, s3)
            } else {
                let d = 3.0 * (p0 - sz) / (1.0 + b);
                (sz + d, sz + b * d)
            };
            let e = ((sx - tx) / p0).abs().max(((sy - ty) / p0).abs());
            worst_axis = worst_axis.max(e);
            sum_axis += e;
            // b from the axes the servo assigns (sorted principal values would bias it).
            sum_b += if b <= 0.5 {
                (sx - sy) / (sz - sy)
            } else {
                (sy - sz) / (sx - sz)
            };
            n += 1.0;
        }
        let (mean_axis, mean_b) = (sum_axis / n, sum_b / n);
        println!(
            "lode {lode}: worst p error {worst_p:.4}, axis error worst {worst_axis:.4} mean {mean_axis:.4} (of p0), mean b {mean_b:.3} (target {b:.3})"
        );
        assert!(worst_p < 0.01, "lode {lode}: p off by {worst_p}");
        // The targets follow the noisy axial stress, so single samples can sit past 1%.
        assert!(
            mean_axis < 0.01,
            "lode {lode}: servoed axes off by {mean_axis} p0 on average"
        );
        assert!((mean_b - b).abs() < 0.05, "lode {lode}: b {mean_b} for {b}");
    }
    let mut w = base.clone();
    let record = test(LoadPath::SimpleShear, 0.08)
        .run(&mut w, |_, _| {})
        .unwrap();
    let worst = record
        .samples
        .iter()
        .filter(|s| s.strain > 0.01)
        .map(|s| (s.m.stress_pa.z_axis.z + p0).abs() / p0)
        .fold(0.0, f64::max);
    let tau = record.samples.last().unwrap().m.stress_pa.z_axis.x.abs();
    println!(
        "simple shear: worst normal stress error {worst:.4}, final |tau|/p0 {:.3}",
        tau / p0
    );
    assert!(worst < 0.01, "normal stress off by {worst}");
    assert!(
        tau / p0 > 0.2,
        "frictional spheres resist simple shear: tau/p {}",
        tau / p0
    );
    // At constant mean stress: the three normal stresses held at p0, so p = p0 and b = ½.
    let mut w = base.clone();
    let record = test(LoadPath::ConstantPShear, 0.08)
        .run(&mut w, |_, _| {})
        .unwrap();
    let late: Vec<_> = record.samples.iter().filter(|s| s.strain > 0.01).collect();
    let worst_p = late
        .iter()
        .map(|s| (s.m.invariants.p_pa / p0 - 1.0).abs())
        .fold(0.0, f64::max);
    let mean_b = late
        .iter()
        .map(|s| {
            let [s1, s2, s3] = s.m.invariants.principal_pa;
            (s2 - s3) / (s1 - s3)
        })
        .sum::<f64>()
        / late.len() as f64;
    let tau = record.samples.last().unwrap().m.stress_pa.z_axis.x.abs();
    println!(
        "simple shear at constant p: worst p error {worst_p:.4}, mean b {mean_b:.3}, final \
         |tau|/p0 {:.3}",
        tau / p0
    );
    assert!(worst_p < 0.01, "p off by {worst_p}");
    assert!((mean_b - 0.5).abs() < 0.05, "b {mean_b}");
    assert!(tau / p0 > 0.2, "tau/p {}", tau / p0);
}

/// The confined true triaxial (rve::protocol, module doc) holds the least principal stress at
/// p0 (the largest, extended), and the b-value, while p follows the deviator.
#[test]
fn confined_true_triaxial_holds_the_confining_stress_and_the_b_value() {
    let p0 = 1e5;
    let base = dense_spheres(300, p0, 0.5);
    for lode in [-30.0, 0.0, 30.0] {
        let mut w = base.clone();
        let path = LoadPath::TrueTriaxial {
            lode_deg: lode,
            confined: true,
        };
        let record = test(path, 0.04).run(&mut w, |_, _| {}).unwrap();
        let b = b_value(lode);
        let late: Vec<_> = record.samples.iter().filter(|s| s.strain > 0.01).collect();
        let n = late.len() as f64;
        let (mut held, mut sum_b, mut p_off) = (0.0, 0.0, 0.0f64);
        for s in &late {
            let sg = s.m.stress_pa;
            let (sx, sy, sz) = (-sg.x_axis.x, -sg.y_axis.y, -sg.z_axis.z);
            // For b ≤ ½ y is the minor axis; for b > ½ x is the major one.
            let (held_axis, b_here) = if b <= 0.5 {
                (sy, (sx - sy) / (sz - sy))
            } else {
                (sx, (sy - sz) / (sx - sz))
            };
            held += (held_axis / p0 - 1.0).abs() / n;
            sum_b += b_here / n;
            p_off = p_off.max((s.m.invariants.p_pa / p0 - 1.0).abs());
        }
        println!(
            "confined lode {lode}: held axis off by {held:.4} p0 on average, mean b {sum_b:.3} \
             (target {b:.3}), p moved by up to {p_off:.3} p0"
        );
        assert!(
            held < 0.01,
            "lode {lode}: confining stress off by {held} p0"
        );
        assert!((sum_b - b).abs() < 0.05, "lode {lode}: b {sum_b} for {b}");
        assert!(
            p_off > 0.1,
            "lode {lode}: p held at p0 ({p_off}): not the confined path"
        );
    }
}

/// Hooked hexapods take the axial load of a compression with next to no lateral stress, so
/// the constant-p path asks for a lateral tension: the servo pulls them (rve::protocol, module
/// doc) and p stays p0. Clamped at a compressive floor, p ran to 9 p0 at 5% strain.
#[test]
fn true_triaxial_holds_p_for_interlocking_grains_by_pulling_them() {
    let p0 = 5e4;
    let hexapod =
        GrainKind::from_grain(&Grain::rods(RodShape::Hexapod, 4e-3, 0.2, 2650.0, 40).unwrap());
    assert!(hexapod.interlocks() && !sphere_kind().interlocks());
    let (cell, bodies) = sandhom::dem::pack::random_loose(&hexapod, 120, 0.08, 3).unwrap();
    let mut w = World::new(
        cell,
        vec![hexapod],
        bodies,
        linear(0.0),
        Integrator {
            local_damping: 0.3,
            ..Integrator::default()
        },
    )
    .unwrap();
    let c = Compaction {
        pressure_pa: p0,
        max_rate_per_s: 20.0,
        response_steps: 200.0,
        criteria: QuasiStatic::default(),
        max_steps: 2_000_000,
    };
    compact(&mut w, &c, |_| {}).unwrap();
    w.set_friction(0.8);
    w.integrator = Integrator::default();
    w.ledger.start(w.kinetic_energy(), w.elastic_energy());
    let record = Test {
        pressure_pa: p0,
        ..test(
            LoadPath::TrueTriaxial {
                lode_deg: -30.0,
                confined: false,
            },
            0.04,
        )
    }
    .run(&mut w, |_, _| {})
    .unwrap();
    let late: Vec<_> = record.samples.iter().filter(|s| s.strain > 0.01).collect();
    let mean_p = late.iter().map(|s| s.m.invariants.p_pa).sum::<f64>() / late.len() as f64;
    let least = late
        .iter()
        .map(|s| s.m.invariants.principal_pa[2])
        .fold(f64::INFINITY, f64::min);
    let most = late
        .iter()
        .map(|s| s.m.invariants.principal_pa[0])
        .fold(0.0, f64::max);
    println!(
        "120 hexapods, p0 {p0}: mean p {mean_p:.0} Pa, largest s1 {most:.0} Pa, least s3 \
         {least:.0} Pa"
    );
    assert!(
        (mean_p / p0 - 1.0).abs() < 0.02,
        "mean p {mean_p} Pa for p0 {p0} Pa"
    );
    assert!(most > 3.0 * p0, "s1 {most} Pa: the hexapods did not lock");
    assert!(least < 0.0, "least s3 {least} Pa: the servo never pulled");
}

#[test]
fn an_elastic_shear_probe_is_reversible_within_two_percent() {
    let mut w = dense_spheres(300, 1e5, 0.5);
    let mut t = test(LoadPath::Triaxial { extension: false }, 0.0005);
    t.probes.pre_strains = vec![0.0];
    let record = t.run(&mut w, |_, _| {}).unwrap();
    let probe = record.probes[0];
    println!("{probe:?}");
    assert!(
        probe.irreversible_fraction < 0.02,
        "the probe left {:.2}% of its stress change",
        100.0 * probe.irreversible_fraction
    );
    // The shear modulus of a dense linear packing is of order kn / d (here 5e7 Pa) times a
    // fraction set by the coordination: positive and well below kn / d.
    let g = probe.tangent_modulus_pa;
    assert!(g > 1e6 && g < 5e7, "tangent shear modulus {g:e} Pa");
}

#[test]
fn frictionless_spheres_shear_without_dilatancy_and_frictional_ones_dilate() {
    let p0 = 1e5;
    let mut results = Vec::new();
    for mu in [0.0, 0.5] {
        let mut w = dense_spheres(300, p0, mu);
        let phi0 = w.measure().solid_fraction;
        let record = test(LoadPath::Triaxial { extension: false }, 0.15)
            .run(&mut w, |_, _| {})
            .unwrap();
        let (points, _) = yield_points(&record.samples, 0.5, None);
        let crit = points.iter().find(|p| p.kind == "critical").unwrap();
        let angle = friction_angle_deg(crit.s1_pa, crit.s3_pa);
        println!(
            "mu {mu}: compacted {phi0:.4}, critical {:.4}, critical angle {angle:.2} deg",
            crit.solid_fraction
        );
        results.push((phi0, crit.solid_fraction, angle));
    }
    let (phi0, phic, angle) = results[0];
    assert!((phic - phi0).abs() < 0.01, "frictionless: {phi0} -> {phic}");
    assert!(angle > 2.0 && angle < 15.0, "frictionless angle {angle}");
    let (phi0, phic, angle) = results[1];
    assert!(
        phi0 - phic > 0.02,
        "frictional spheres dilate: {phi0} -> {phic}"
    );
    assert!(
        angle > results[0].2 + 5.0,
        "friction raises the angle: {angle}"
    );
}

/// Slow (two 1000-sphere tests to 20%): `cargo test --release --test rve -- --ignored`.
#[test]
#[ignore]
fn halving_the_inertial_number_changes_the_critical_angle_by_under_one_degree() {
    let base = dense_spheres(1000, 1e5, 0.5);
    let mut angles = Vec::new();
    for i in [2.5e-4, 1.25e-4] {
        let mut w = base.clone();
        let mut t = test(LoadPath::Triaxial { extension: false }, 0.2);
        t.inertial_number = i;
        t.sample_steps = (500.0 * 2.5e-4 / i) as u64;
        let record = t.run(&mut w, |_, _| {}).unwrap();
        let (points, _) = yield_points(&record.samples, 0.5, None);
        let crit = points.iter().find(|p| p.kind == "critical").unwrap();
        let angle = friction_angle_deg(crit.s1_pa, crit.s3_pa);
        println!(
            "I = {i:e}: critical angle {angle:.3} deg, solid fraction {:.4}",
            crit.solid_fraction
        );
        angles.push(angle);
    }
    assert!((angles[0] - angles[1]).abs() < 1.0, "{angles:?}");
}

#[test]
fn rve_command_reports_the_summary_keys_and_yield_points() {
    let dir = std::env::temp_dir().join(format!("sandhom-rve-{}", std::process::id()));
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .args([
            "rve",
            "--scene",
            "scenes/triaxial_spheres.toml",
            "--set",
            "grains=150",
        ])
        .args([
            "--set",
            "max_strain=0.03",
            "--set",
            "test.sample_steps=200",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "peak_friction_angle_deg",
        "critical_friction_angle_deg",
        "critical_solid_fraction",
        "critical_coordination",
        "inertial_number",
        "seed",
    ] {
        assert!(s[key].is_number(), "summary.json lacks {key}: {s}");
    }
    let kinds: Vec<&str> = s["yield_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["kind"].as_str().unwrap())
        .collect();
    assert!(
        kinds.contains(&"peak") && kinds.contains(&"critical"),
        "{kinds:?}"
    );
    for p in s["yield_points"].as_array().unwrap() {
        let (s1, s2, s3) = (
            p["s1_pa"].as_f64().unwrap(),
            p["s2_pa"].as_f64().unwrap(),
            p["s3_pa"].as_f64().unwrap(),
        );
        assert!(
            s1 >= s2 && s2 >= s3 && s3 > 0.0,
            "compression-positive, ordered: {p}"
        );
    }
    let peak = s["peak_friction_angle_deg"].as_f64().unwrap();
    assert!(peak > 10.0 && peak < 45.0, "peak friction angle {peak}");
    // The critical state's uncertainty: batch means over the window, their standard errors
    // positive and small against the values, the steady flag the two trend tests'.
    let w = &s["critical_window"];
    for key in ["sin_phi", "solid_fraction"] {
        let b = &w[key];
        assert!(b["standard_error"].as_f64().unwrap() > 0.0, "{key}: {b}");
        assert!(b["batches"].as_u64().unwrap() >= 3, "{key}: {b}");
        assert!(b["trend_t"].as_f64().unwrap().is_finite(), "{key}: {b}");
    }
    let both = w["sin_phi"]["steady"].as_bool().unwrap()
        && w["solid_fraction"]["steady"].as_bool().unwrap();
    assert_eq!(w["steady"].as_bool().unwrap(), both, "{w}");
    let se = s["critical_friction_angle_standard_error_deg"]
        .as_f64()
        .unwrap();
    assert!(se > 0.0 && se < 5.0, "standard error {se} deg");
    let se = s["critical_solid_fraction_standard_error"]
        .as_f64()
        .unwrap();
    assert!(se > 0.0 && se < 0.05, "standard error {se}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_rve_recording_passes_the_rerun_cli_and_holds_grains_cell_stress_and_scalars() {
    let dir = std::env::temp_dir().join(format!("sandhom-rve-rrd-{}", std::process::id()));
    let rrd = dir.join("rve.rrd");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .args(["rve", "--scene", "scenes/triaxial_spheres.toml"])
        .args(["--set", "grains=200", "--set", "max_strain=0.02"])
        .args(["--set", "test.rerun_interval_steps=500", "--out"])
        .arg(dir.join("out"))
        .arg("--rrd")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    common::assert_recording(
        &rrd,
        &[
            "rve/grains/sphere",
            "rve/cell",
            "rve/contacts",
            "rve/stress",
            "rve/scalars/p_pa",
            "rve/scalars/q_over_p",
            "rve/scalars/energy/work_j",
            "rve/path/pq",
        ],
    );
}

/// A test run until steady that is too short for its critical state ends by its cap and
/// says so; its critical window is the stated one; a steady window with too few samples, or a
/// triaxial cap that would flatten the cell, is refused (exit 2, the key named).
#[test]
fn a_test_run_until_steady_ends_by_its_cap_and_says_so() {
    let dir = std::env::temp_dir().join(format!("sandhom-rve-cap-{}", std::process::id()));
    let run = |sets: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_sandhom"));
        c.args(["rve", "--scene", "scenes/triaxial_spheres.toml"])
            .args(["--set", "grains=150", "--overwrite", "--out"])
            .arg(&dir);
        for s in sets {
            c.args(["--set", s]);
        }
        c.output().unwrap()
    };
    let o = run(&[
        "max_strain=0.03",
        "test.sample_steps=200",
        "test.steady_window=0.015",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["ended_by"], "cap", "{s}");
    assert_eq!(s["steady_window"].as_f64(), Some(0.015));
    let end = s["end_strain"].as_f64().unwrap();
    assert!((0.03..0.031).contains(&end), "end strain {end}");
    let w = &s["critical_window"];
    assert!(!w["steady"].as_bool().unwrap(), "{w}");
    // Averaged over the samples of the stated window (MSER's start, in the series' second
    // half here, would be later).
    let from = w["strain_from"].as_f64().unwrap();
    let stated = end - 0.015;
    assert!(
        (stated..stated + 1e-3).contains(&from),
        "window from {from} to {end}"
    );
    for (set, names) in [
        (
            ["max_strain=0.03", "test.steady_window=0.02"],
            &["test.steady_window", "samples", "test.sample_steps"][..],
        ),
        (
            ["max_strain=0.6", "test.steady_window=0.1"],
            &["test.max_strain", "flattens", "simple_shear_constant_p"][..],
        ),
    ] {
        let o = run(&[set[0], set[1], "test.sample_steps=2000"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set:?}: {err}");
        for n in names {
            assert!(err.contains(n), "{set:?}: the message misses {n:?}: {err}");
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}
