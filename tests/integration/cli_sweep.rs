//! `sandhom sweep`: the grid's outputs, and a killed-then-resumed sweep gives the same files as
//! an uninterrupted one.

use crate::common;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const SCENE: &str = r#"
[grain]
shape = "sphere"
radius_m = 1e-3

[packing]
grains = 200
seed = 4
pressure_pa = 1e5

[contact]
law = "linear"
youngs_pa = 1e8
friction = 0.5

[test]
protocol = "true_triaxial"
max_strain = 0.03
sample_steps = 250
probe_strains = [0.0, 0.005]

[sweep]
pressures_pa = [5e4, 1e5]
lode_deg = [-30, 30]
"#;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sandhom-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sweep(scene: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sandhom"));
    c.args(["sweep", "--jobs", "1", "--scene"])
        .arg(scene)
        .arg("--out")
        .arg(out);
    c
}

fn summaries(out: &Path) -> usize {
    std::fs::read_dir(out.join("points"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter(|e| e.path().join("summary.json").exists())
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn a_killed_and_resumed_sweep_writes_what_an_uninterrupted_one_does() {
    let base = dir("scene");
    let scene = base.join("sweep.toml");
    std::fs::write(&scene, SCENE).unwrap();

    let whole = dir("whole");
    let rrd = whole.join("sweep.rrd");
    let o = sweep(&scene, &whole)
        .arg("--rrd")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        summaries(&whole),
        6,
        "two pressures x (two Lode angles + isotropic)"
    );
    // The sweep's recording: valid for the real Rerun CLI, with the yield points.
    common::assert_recording(&rrd, &["rve/yield_points/pq", "rve/yield_points/principal"]);

    // Kill the second run as soon as its first test is done.
    let resumed = dir("resumed");
    let mut child = sweep(&scene, &resumed)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while summaries(&resumed) == 0 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no test finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let finished_early = child.try_wait().unwrap().is_some();
    child.kill().unwrap();
    child.wait().unwrap();
    let done_at_kill = summaries(&resumed);
    assert!(
        !finished_early && done_at_kill < 6,
        "the sweep was not interrupted ({done_at_kill} done)"
    );
    let o = sweep(&scene, &resumed).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(resumed.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(
        report["skipped"].as_u64().unwrap() as usize,
        done_at_kill,
        "the finished tests are skipped: {report}"
    );

    for file in ["yield_points.csv", "elastic.csv"] {
        let a = std::fs::read_to_string(whole.join(file)).unwrap();
        let b = std::fs::read_to_string(resumed.join(file)).unwrap();
        assert!(a == b, "{file} differs after resuming");
    }

    // The files have the documented columns and a yield point of each kind per shear test.
    let yp = std::fs::read_to_string(whole.join("yield_points.csv")).unwrap();
    let mut lines = yp.lines();
    assert_eq!(
        lines.next().unwrap(),
        "shape,friction,contact_law,pressure_pa,lode_target_deg,kind,s1_pa,s2_pa,s3_pa,p_pa,q_pa,lode_deg,solid_fraction,seed,sin_phi_standard_error,solid_fraction_standard_error"
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    for lode in ["-30.0", "30.0"] {
        for kind in ["peak", "critical"] {
            assert!(
                rows.iter().any(|r| r[4] == lode && r[5] == kind),
                "no {kind} point at Lode {lode}:\n{yp}"
            );
        }
    }
    for r in &rows {
        let v: Vec<f64> = r[6..9].iter().map(|x| x.parse().unwrap()).collect();
        assert!(v[0] >= v[1] && v[1] >= v[2] && v[2] > 0.0, "{r:?}");
        // The seed, and the standard errors of each peak and critical point (the fit's
        // weights); the dissipation point has none.
        assert!(r[13].parse::<u64>().is_ok(), "{r:?}");
        if r[5] == "dissipation" {
            assert!(r[14].is_empty() && r[15].is_empty(), "{r:?}");
        } else {
            for se in &r[14..16] {
                let se: f64 = se.parse().unwrap();
                assert!(se > 0.0 && se < 0.1, "{r:?}");
            }
        }
    }
    let el = std::fs::read_to_string(whole.join("elastic.csv")).unwrap();
    assert!(
        el.starts_with("shape,friction,contact_law,kind,strain,stress_pa,modulus_pa,p_pa\n"),
        "{el}"
    );
    for kind in [",bulk,", ",shear_tangent,", ",shear_secant,"] {
        assert!(el.contains(kind), "elastic.csv has no {kind} rows");
    }

    // The fit of this sweep: a valid card, four plots, a recording the Rerun CLI reads.
    let card = base.join("card.toml");
    let rrd = base.join("fit.rrd");
    let o = Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .args(["fit", "--resamples", "50"])
        .arg(&whole)
        .arg("--out")
        .arg(&card)
        .arg("--rrd")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    for model in [
        "mohr_coulomb",
        "nonlinear_mc",
        "drucker_prager",
        "best by AIC",
    ] {
        assert!(table.contains(model), "{table}");
    }
    let c = sandhom::material::MaterialCard::load(&card).unwrap();
    let mc = c.yield_surface.mohr_coulomb.unwrap();
    assert!(
        mc.friction_angle_deg > 10.0 && mc.friction_angle_deg < 40.0,
        "{mc:?}"
    );
    assert!(
        c.density_kgm3 > 1400.0 && c.density_kgm3 < 1800.0,
        "{}",
        c.density_kgm3
    );
    let prov = c.provenance.unwrap();
    assert_eq!(prov.shapes, vec!["sphere".to_string()]);
    assert_eq!(prov.seeds, vec![4]);
    assert_eq!(prov.git_commit.len(), 40, "{}", prov.git_commit);
    for png in ["meridian", "pi_plane", "mohr", "elasticity"] {
        let path = base.join(format!("card_{png}.png"));
        let bytes = std::fs::read(&path).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000,
            "{}",
            path.display()
        );
    }
    common::assert_recording(
        &rrd,
        &[
            "fit/yield_points",
            "fit/surfaces/mohr_coulomb",
            "fit/surfaces/nonlinear_mc",
            "fit/surfaces/drucker_prager",
        ],
    );

    // Faults in the inputs: exit 2 and a message naming them.
    let fit_err = |dir: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_sandhom"))
            .arg("fit")
            .arg(dir)
            .arg("--out")
            .arg(base.join("x.toml"))
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let bad = base.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::copy(whole.join("elastic.csv"), bad.join("elastic.csv")).unwrap();
    std::fs::write(
        bad.join("yield_points.csv"),
        yp.replacen("s2_pa", "s2_kpa", 1),
    )
    .unwrap();
    let e = fit_err(&bad);
    assert!(e.contains("missing column \"s2_pa\""), "{e}");
    let few: String = yp.lines().take(3).map(|l| format!("{l}\n")).collect();
    std::fs::write(bad.join("yield_points.csv"), few).unwrap();
    let e = fit_err(&bad);
    assert!(e.contains("needs at least"), "{e}");
    let mut nan_rows: Vec<String> = yp.lines().map(str::to_owned).collect();
    // A NaN in s1 of the first critical row.
    let row = nan_rows
        .iter_mut()
        .find(|l| l.contains(",critical,"))
        .unwrap();
    let mut cells: Vec<String> = row.split(',').map(str::to_owned).collect();
    cells[6] = "NaN".into();
    *row = cells.join(",");
    std::fs::write(bad.join("yield_points.csv"), nan_rows.join("\n")).unwrap();
    let e = fit_err(&bad);
    assert!(
        e.contains("not finite") || e.contains("not a number"),
        "{e}"
    );

    // A rerun into the folder with other settings stops before running anything, naming
    // the setting; the finished tests and the aggregates stay as they were.
    let before = std::fs::read(whole.join("yield_points.csv")).unwrap();
    let o = sweep(&scene, &whole)
        .args(["--set", "test.max_strain=0.02"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("test.max_strain: 0.03 in the folder, 0.02 asked")
            && err.contains("6 finished"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(whole.join("yield_points.csv")).unwrap(),
        before
    );
    assert!(!whole.join("sweep.lock").exists(), "the lock is let go");
    // The same settings again: every test skipped.
    let o = sweep(&scene, &whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(report["skipped"], 6, "{report}");
    // A folder another live sweep holds is refused; a lock its process left behind is not.
    std::fs::write(whole.join("sweep.lock"), std::process::id().to_string()).unwrap();
    let o = sweep(&scene, &whole).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("sweep.lock") && err.contains("another sweep"),
        "{err}"
    );
    std::fs::write(whole.join("sweep.lock"), u32::MAX.to_string()).unwrap();
    let o = sweep(&scene, &whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!whole.join("sweep.lock").exists());

    for d in [base, whole, resumed] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn sweep_without_a_grid_is_an_input_error() {
    let base = dir("nogrid");
    let scene = base.join("plain.toml");
    std::fs::write(&scene, SCENE.split("[sweep]").next().unwrap()).unwrap();
    let o = sweep(&scene, &base.join("out")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[sweep]"), "{err}");
    std::fs::remove_dir_all(base).unwrap();
}
