//! Bad and extreme inputs as an adversarial user gives them (issue: trust): each case asserts
//! the exit code, that the message names the file or key at fault, that no input file was
//! changed and that no stale result was kept. One case a row, the command and what it must
//! say; the sweep's resume with other settings is in `cli_sweep`.

use crate::common::{self, exit_2_naming, sandhom};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    common::scratch("bad", name)
}

/// Every file under `dir` with its bytes, to show that a refused command changed nothing.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.clone(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// A DEM run small enough for a test: 40 spheres sheared to 1%.
const FAST: [&str; 6] = [
    "--set",
    "grains=40",
    "--set",
    "strain=0.01",
    "--set",
    "loading.output_interval_steps=2000",
];

fn dem(scene: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "dem",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(&FAST);
    args.extend_from_slice(extra);
    sandhom(&args)
}

/// Exit 2, the message naming each of `names`, and nothing under `dir` changed.
fn refused(o: &Output, names: &[&str], dir: &Path, before: &[(PathBuf, Vec<u8>)], case: &str) {
    exit_2_naming(o, names, case);
    assert!(snapshot(dir) == before, "{case}: files changed");
}

#[test]
fn an_output_folder_holds_one_run_and_no_output_overwrites_an_input() {
    let dir = scratch("one-run");
    let scene = dir.join("shear.toml");
    std::fs::copy("scenes/rve_shear_spheres.toml", &scene).unwrap();
    let out = dir.join("out");
    let o = dem(&scene, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // A second run into the folder of the first is refused and changes nothing.
    let before = snapshot(&dir);
    let o = dem(&scene, &out, &["--set", "seed=7"]);
    refused(
        &o,
        &["--overwrite", "summary.json", out.to_str().unwrap()],
        &dir,
        &before,
        "rerun",
    );

    // An output over an input: the recording over the scene (by another path to it too).
    let o = dem(
        &scene,
        &dir.join("out2"),
        &["--rrd", scene.to_str().unwrap()],
    );
    refused(
        &o,
        &["shear.toml", "the scene"],
        &dir,
        &before,
        "--rrd over the scene",
    );
    let other_path = dir.join("out").join("..").join("shear.toml");
    let o = dem(
        &scene,
        &dir.join("out2"),
        &["--rrd", other_path.to_str().unwrap()],
    );
    refused(
        &o,
        &["the scene"],
        &dir,
        &before,
        "--rrd over the scene by another path",
    );

    // With --overwrite the earlier run goes, the new one is the folder's only run.
    let o = dem(&scene, &out, &["--set", "seed=7", "--overwrite"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["seed"], 7, "{summary}");
    // A scene refused before anything runs clears nothing: the earlier run stays whole.
    let o = dem(&scene, &out, &["--overwrite", "--set", "loading.strain=-1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        out.join("summary.json").exists(),
        "a refused scene cleared the folder"
    );

    // fit: the card over the sweep's own files.
    let sweep = dir.join("sweep");
    std::fs::create_dir_all(&sweep).unwrap();
    std::fs::write(sweep.join("yield_points.csv"), "shape\n").unwrap();
    std::fs::write(sweep.join("elastic.csv"), "shape\n").unwrap();
    let before = snapshot(&dir);
    for target in ["yield_points.csv", "elastic.csv"] {
        let card = sweep.join(target);
        let o = sandhom(&[
            "fit",
            sweep.to_str().unwrap(),
            "--out",
            card.to_str().unwrap(),
        ]);
        refused(&o, &[target, "input"], &dir, &before, "fit over its input");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_mpm_run_neither_overwrites_its_card_nor_an_earlier_run() {
    let dir = scratch("mpm");
    let card = dir.join("sand.toml");
    std::fs::copy("assets/materials/sand_mc30.toml", &card).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("summary.json"), "{}").unwrap();
    let before = snapshot(&dir);
    let args = |rrd: &Path, extra: &[&'static str]| {
        let mut v = vec!["--rrd", rrd.to_str().unwrap(), "--set", "end_time_s=0.001"];
        v.extend_from_slice(extra);
        common::column(card.to_str().unwrap(), out.to_str().unwrap(), &v)
    };
    let run = |v: Vec<String>| {
        Command::new(env!("CARGO_BIN_EXE_sandhom"))
            .args(v)
            .output()
            .unwrap()
    };
    let o = run(args(&card, &["--overwrite"]));
    refused(
        &o,
        &["sand.toml", "the material card"],
        &dir,
        &before,
        "--rrd over the card",
    );
    let o = run(args(&dir.join("run.rrd"), &[]));
    refused(
        &o,
        &["--overwrite", "summary.json"],
        &dir,
        &before,
        "mpm rerun",
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// Faults an override brings name that `--set`, not the scene file; each exit 2.
#[test]
fn an_override_at_fault_is_named() {
    let dir = scratch("sets");
    let out = dir.join("out");
    let cases: [(&str, &str, &[&str]); 6] = [
        (
            "scenes/rve_shear_spheres.toml",
            "friction=abc",
            &["--set friction=abc", "contact", "friction"],
        ),
        (
            "scenes/triaxial_spheres.toml",
            "strain=0.1",
            &["--set strain=0.1", "short for `loading.strain`"],
        ),
        (
            "scenes/rve_shear_spheres.toml",
            "grains=-5",
            &["--set grains=-5"],
        ),
        (
            "scenes/rve_shear_spheres.toml",
            "friction=0.3\n[x]",
            &["line break"],
        ),
        (
            "scenes/rve_shear_spheres.toml",
            "friction=inf",
            &["--set friction=inf", "contact.friction is inf", "finite"],
        ),
        (
            "scenes/demo_sweep.toml",
            "sweep.pressures_pa=[1e5, nan]",
            &["sweep.pressures_pa[1] is NaN", "finite"],
        ),
    ];
    for (scene, set, names) in cases {
        let command = if scene.contains("triaxial") {
            "rve"
        } else if scene.contains("sweep") {
            "sweep"
        } else {
            "dem"
        };
        let o = sandhom(&[
            command,
            "--scene",
            scene,
            "--set",
            set,
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = exit_2_naming(&o, names, set);
        assert!(
            !out.exists(),
            "{set:?}: a refused scene wrote {}",
            out.display()
        );
        if set == "friction=abc" {
            assert!(
                !err.contains("short for"),
                "a wrong value is not a missing table: {err}"
            );
        }
    }
    // A number that is not finite in the file itself names the file and the key.
    let scene = dir.join("nan.toml");
    let text = std::fs::read_to_string("scenes/rve_shear_spheres.toml").unwrap();
    assert!(text.contains("friction = 0.5"));
    std::fs::write(&scene, text.replace("friction = 0.5", "friction = nan")).unwrap();
    let o = sandhom(&[
        "dem",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    exit_2_naming(
        &o,
        &["nan.toml", "contact.friction is NaN"],
        "nan in the file",
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn zero_frames_are_no_frames() {
    let dir = scratch("frames");
    let out = dir.join("out");
    let args = common::column(
        "assets/materials/sand_mc30.toml",
        out.to_str().unwrap(),
        &["--set", "end_time_s=0.002", "--frames", "0"],
    );
    let o = sandhom(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !out.join("frames").exists(),
        "--frames 0 wrote a frames folder"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["frames_written"], 0, "{summary}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Sizes and counts past what a run can hold, or a pressure the contacts cannot carry: refused
/// before anything is allocated or stepped (exit 2, the key named, at once), where they
/// panicked, aborted on an allocation or ran for ever.
#[test]
fn runs_too_large_or_too_long_are_refused_before_they_start() {
    let dir = scratch("limits");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let dem = |set: &'static str| -> Vec<String> {
        [
            "dem",
            "--scene",
            "scenes/rve_shear_spheres.toml",
            "--set",
            set,
            "--out",
            o,
        ]
        .map(String::from)
        .to_vec()
    };
    let mpm = |set: &'static str| -> Vec<String> {
        [
            "mpm",
            "--scene",
            "scenes/column_collapse.toml",
            "--material",
            "assets/materials/sand_mc30.toml",
            "--set",
            set,
            "--out",
            o,
        ]
        .map(String::from)
        .to_vec()
    };
    let cases: Vec<(Vec<String>, &[&str])> = vec![
        (dem("grain.radius_m=1e150"), &["grain.radius_m"]),
        (dem("grain.radius_m=1e-200"), &["grain.radius_m"]),
        (dem("grains=1000000000000000000"), &["packing.grains"]),
        (dem("grain.density_kgm3=1e-300"), &["grain.density_kgm3"]),
        (dem("pressure_pa=1e12"), &["packing.pressure_pa", "κ"]),
        (dem("pressure_pa=1e8"), &["packing.pressure_pa", "κ"]),
        (mpm("aspect=1e6"), &["column.aspect", "bytes free"]),
        (mpm("dx_m=1e-6"), &["numerics.dx_m", "bytes free"]),
        (mpm("end_time_s=inf"), &["numerics.end_time_s"]),
        (
            mpm("column.width_m=1e-6"),
            &["numerics.end_time_s", "time steps"],
        ),
        (
            ["bench", "mpm", "--grid", "100000"]
                .map(String::from)
                .to_vec(),
            &["--grid"],
        ),
        (
            [
                "sweep",
                "--scene",
                "scenes/demo_sweep.toml",
                "--set",
                "sweep.pressures_pa=[1e5, 1e12]",
                "--out",
                o,
            ]
            .map(String::from)
            .to_vec(),
            &["packing.pressure_pa", "κ"],
        ),
    ];
    for (args, names) in cases {
        let started = std::time::Instant::now();
        let run = Command::new(env!("CARGO_BIN_EXE_sandhom"))
            .args(&args)
            .output()
            .unwrap();
        exit_2_naming(&run, names, &format!("{args:?}"));
        assert!(
            started.elapsed() < std::time::Duration::from_secs(20),
            "{args:?} took {:?} to be refused",
            started.elapsed()
        );
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// The summary.json a failed run leaves: its error, naming `names`.
fn summary_error(out: &Path, names: &[&str], case: &str) {
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let error = summary["error"].as_str().unwrap_or_else(|| {
        panic!("{case}: summary.json records no error: {summary}");
    });
    for n in names {
        assert!(
            error.contains(n),
            "{case}: summary.json's error misses {n:?}: {error}"
        );
    }
}

/// Loadings no packing can follow and tests too short to have yield points are refused with
/// exit 2 and the key; a state that leaves physics during a run stops it with exit 1, the
/// step and the quantity; either way summary.json records the error (issue 36, item 3).
#[test]
fn impossible_physics_is_an_error_not_a_result() {
    let dir = scratch("physics");
    let out = dir.join("out");
    let cases: [(&str, &str, i32, &[&str]); 4] = [
        (
            "dem",
            "loading.velocity_gradient_per_s=[[-1e6,0,0],[0,-1e6,0],[0,0,-1e6]]",
            2,
            &["loading.velocity_gradient_per_s", "per time step"],
        ),
        (
            "dem",
            "loading.velocity_gradient_per_s=[[0,1e9,0],[0,0,0],[0,0,0]]",
            2,
            &["loading.velocity_gradient_per_s", "per time step"],
        ),
        // Below the per-step limit, but the cell is squeezed until the contacts, too soft for
        // the stress it reaches, overlap by a third of the grain.
        (
            "dem",
            "loading.velocity_gradient_per_s=[[-300,0,0],[0,-300,0],[0,0,-300]]",
            1,
            &["step", "overlap", "κ", "hint"],
        ),
        (
            "rve",
            "max_strain=1e-12",
            2,
            &["test.max_strain", "samples"],
        ),
    ];
    for (command, set, code, names) in cases {
        let scene = if command == "dem" {
            "scenes/rve_shear_spheres.toml"
        } else {
            "scenes/triaxial_spheres.toml"
        };
        let mut args = vec![
            command,
            "--scene",
            scene,
            "--set",
            "grains=40",
            "--set",
            set,
        ];
        if command == "dem" {
            args.extend(["--set", "strain=0.3"]);
        }
        args.extend(["--out", out.to_str().unwrap(), "--overwrite"]);
        let o = sandhom(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{set}: {err}");
        for n in names {
            assert!(err.contains(n), "{set}: the message misses {n:?}: {err}");
        }
        summary_error(&out, names, set);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// `fit` on data no surface can be fitted to, or with settings that give no intervals: exit 2
/// naming the file or flag, no card written (where it gave R² = 1 or NaN).
#[test]
fn a_fit_on_degenerate_data_is_refused() {
    let dir = scratch("fit");
    let card = dir.join("card.toml");
    let same = [(1e5, [2e5, 1e5, 1e5]); 8];
    let wrong_sign: Vec<_> = [5e4, 1e5, 2e5, 5e4, 1e5, 2e5]
        .iter()
        .map(|&p| (p, [-p, -p, -2.0 * p]))
        .collect();
    let good: Vec<_> = [5e4, 1e5, 2e5, 5e4, 1e5, 2e5]
        .iter()
        .map(|&p| (p, [2.0 * p, p, p]))
        .collect();
    // (name, the points, extra flags, what the message names)
    type Case<'a> = (&'a str, &'a [common::Row], &'a [&'a str], &'a [&'a str]);
    let cases: [Case; 5] = [
        ("same", &same, &[], &["yield_points.csv", "one pressure"]),
        (
            "sign",
            &wrong_sign,
            &[],
            &["yield_points.csv", "not a compression"],
        ),
        ("resamples", &good, &["--resamples", "0"], &["--resamples"]),
        (
            "density",
            &good,
            &["--grain-density=-5"],
            &["--grain-density"],
        ),
        (
            "density-inf",
            &good,
            &["--grain-density=inf"],
            &["--grain-density"],
        ),
    ];
    for (name, rows, extra, names) in cases {
        let sweep = dir.join(name);
        common::sweep_files(&sweep, rows);
        let mut args = vec![
            "fit",
            sweep.to_str().unwrap(),
            "--out",
            card.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        exit_2_naming(&sandhom(&args), names, name);
        assert!(!card.exists(), "{name}: a card was written");
    }
    // The same files with good points fit (the cases fail for their fault, not the files').
    let sweep = dir.join("good");
    common::sweep_files(&sweep, &good);
    let o = sandhom(&[
        "fit",
        sweep.to_str().unwrap(),
        "--out",
        card.to_str().unwrap(),
        "--resamples",
        "20",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(dir).unwrap();
}

/// Values in a card or a mesh outside what their quantities can be: exit 2 naming the key, at
/// once (a stiff or light card ran until the MPM's step limit; a mesh at 1e300 was called
/// degenerate with an area of inf).
#[test]
fn cards_and_meshes_out_of_range_are_named() {
    let dir = scratch("ranges");
    let text = std::fs::read_to_string("assets/materials/sand_mc30.toml").unwrap();
    let out = dir.join("out");
    for (key, from, to) in [
        (
            "elasticity.bulk_modulus_pa",
            "bulk_modulus_pa = 1.667e7",
            "bulk_modulus_pa = 1.667e17",
        ),
        (
            "density_kgm3",
            "density_kgm3 = 1600.0",
            "density_kgm3 = 1e-300",
        ),
        (
            "density_kgm3",
            "density_kgm3 = 1600.0",
            "density_kgm3 = nan",
        ),
    ] {
        assert!(text.contains(from), "the card changed: {from}");
        let card = dir.join("card.toml");
        std::fs::write(&card, text.replace(from, to)).unwrap();
        let args = common::column(card.to_str().unwrap(), out.to_str().unwrap(), &[]);
        let o = sandhom(&args.iter().map(String::as_str).collect::<Vec<_>>());
        exit_2_naming(&o, &[key, "card.toml"], to);
        assert!(!out.exists(), "{to}: wrote {}", out.display());
    }
    let mut obj = String::new();
    for line in std::fs::read_to_string("assets/dolos.obj").unwrap().lines() {
        match line.strip_prefix("v ") {
            Some(v) => {
                let x: Vec<f64> = v
                    .split_whitespace()
                    .map(|c| c.parse::<f64>().unwrap() * 1e300)
                    .collect();
                obj += &format!("v {:e} {:e} {:e}\n", x[0], x[1], x[2]);
            }
            None => obj += &format!("{line}\n"),
        }
    }
    let mesh = dir.join("huge.obj");
    std::fs::write(&mesh, obj).unwrap();
    let o = sandhom(&["mass", mesh.to_str().unwrap()]);
    let err = exit_2_naming(&o, &["huge.obj", "extent", "rescale"], "mesh at 1e300");
    assert!(!err.contains("inf"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}
