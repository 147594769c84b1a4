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
        let mut v: Vec<String> = [
            "mpm",
            "--scene",
            "scenes/column_collapse.toml",
            "--material",
            card.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--rrd",
            rrd.to_str().unwrap(),
            "--set",
            "end_time_s=0.001",
        ]
        .map(String::from)
        .to_vec();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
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
    let cases: [(&str, &str, &[&str]); 4] = [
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
    ];
    for (scene, set, names) in cases {
        let command = if scene.contains("triaxial") {
            "rve"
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
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn zero_frames_are_no_frames() {
    let dir = scratch("frames");
    let out = dir.join("out");
    let o = sandhom(&[
        "mpm",
        "--scene",
        "scenes/column_collapse.toml",
        "--material",
        "assets/materials/sand_mc30.toml",
        "--set",
        "end_time_s=0.002",
        "--frames",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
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
