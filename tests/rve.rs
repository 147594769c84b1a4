//! The RVE lab: the servo holds its stress targets.

use sandhom::dem::pack::dense_packing;
use sandhom::dem::{ContactModel, GrainKind, Integrator, Law, World};
use sandhom::grain::Grain;
use sandhom::rve::Triaxial;

fn dense_spheres(count: usize, pressure_pa: f64, mu: f64) -> World {
    let kind = GrainKind::from_grain(&Grain::sphere(1e-3, 2650.0).unwrap());
    let model = ContactModel::new(
        Law::Linear {
            kn_npm: 1e5,
            kt_npm: 3e4,
        },
        mu,
        0.5,
    );
    dense_packing(kind, count, pressure_pa, model, Integrator::default(), 2).unwrap()
}

#[test]
fn triaxial_servo_holds_the_lateral_stress_within_one_percent() {
    let p0 = 1e5;
    let mut w = dense_spheres(300, p0, 0.5);
    let test = Triaxial {
        pressure_pa: p0,
        inertial_number: 2.5e-4,
        max_strain: 0.03,
        extension: false,
        sample_steps: 500,
    };
    let samples = test.run(&mut w, |_, _| {}).unwrap();
    let mut worst = 0.0f64;
    let mut q_over_p = 0.0f64;
    for m in &samples {
        let ezz = m.strain.z_axis.z - samples[0].strain.z_axis.z;
        if ezz.abs() < 0.005 {
            continue; // the servo's transient
        }
        for s in [m.stress_pa.x_axis.x, m.stress_pa.y_axis.y] {
            worst = worst.max((s + p0).abs() / p0);
        }
        q_over_p = q_over_p.max(m.invariants.q_pa / m.invariants.p_pa);
    }
    println!(
        "worst lateral error {:.3}%, peak q/p {q_over_p:.3}, {} samples",
        100.0 * worst,
        samples.len()
    );
    assert!(worst < 0.01, "lateral stress off by {:.2}%", 100.0 * worst);
    assert!(
        q_over_p > 0.3,
        "frictional spheres carry deviatoric stress: q/p {q_over_p}"
    );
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
    std::fs::remove_dir_all(dir).unwrap();
}
