//! `sandhom dem` as a user runs it: outputs, the ledger, a Rerun recording checked by the
//! real Rerun CLI, and clear errors for bad scenes.

use crate::common::{self, sandhom};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    common::scratch("dem", name)
}

#[test]
fn a_short_shear_run_writes_series_summary_and_a_valid_recording() {
    let dir = scratch("run");
    let out = dir.join("out");
    let rrd = dir.join("rec.rrd");
    let o = sandhom(&[
        "dem",
        "--scene",
        "scenes/rve_shear_spheres.toml",
        "--set",
        "grains=150",
        "--set",
        "strain=0.03",
        "--set",
        "loading.rerun_interval_steps=2000",
        "--out",
        out.to_str().unwrap(),
        "--rrd",
        rrd.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let header: Vec<&str> = series.lines().next().unwrap().split(',').collect();
    for col in [
        "time_s",
        "exx",
        "eyy",
        "ezz",
        "exy",
        "exz",
        "eyz",
        "sxx_pa",
        "syy_pa",
        "szz_pa",
        "sxy_pa",
        "sxz_pa",
        "syz_pa",
        "p_pa",
        "q_pa",
        "solid_fraction",
        "coordination",
        "work_j",
        "kinetic_j",
        "elastic_j",
        "dissipated_friction_j",
        "dissipated_damping_j",
        "dissipated_local_j",
    ] {
        assert!(header.contains(&col), "series.csv lacks {col}");
    }
    let rows: Vec<Vec<&str>> = series
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert!(rows.iter().any(|r| r[0] == "loading") && rows.len() > 10);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["grains"], 150);
    assert_eq!(summary["seed"], 1);
    let rel = summary["ledger"]["imbalance_relative_to_work"]
        .as_f64()
        .unwrap();
    assert!(rel.abs() < 1e-3, "ledger off by {rel:e} of the work");
    assert!(summary["final"]["solid_fraction"].as_f64().unwrap() > 0.6);

    // The real Rerun CLI accepts the file and sees the documented entity paths.
    common::assert_recording(
        &rrd,
        &[
            "rve/grains/sphere",
            "rve/cell",
            "rve/contacts",
            "rve/stress",
            "rve/scalars/p_pa",
        ],
    );
    std::fs::remove_dir_all(dir).unwrap();
}

fn expect_exit_2(args: &[&str], needles: &[&str]) {
    let o = sandhom(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {err:?} lacks {n:?}");
    }
}

#[test]
fn bad_scenes_exit_2_with_file_and_line() {
    let dir = scratch("bad");
    let scene = std::fs::read_to_string("scenes/rve_shear_spheres.toml").unwrap();
    let typo = dir.join("typo.toml");
    std::fs::write(&typo, scene.replace("friction = 0.5", "frction = 0.5")).unwrap();
    expect_exit_2(
        &[
            "dem",
            "--scene",
            typo.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ],
        &["typo.toml", "frction", "line"],
    );
    let out = dir.to_str().unwrap();
    expect_exit_2(
        &["dem", "--scene", "no/such.toml", "--out", out],
        &["no/such.toml"],
    );
    let base = [
        "dem",
        "--scene",
        "scenes/rve_shear_spheres.toml",
        "--out",
        out,
    ];
    for (set, needle) in [
        ("friction=-1", "friction"),
        ("contact_law=plastic", "linear or hertz"),
        ("grains=1", "grains"),
        ("strain=0", "strain"),
        ("nonsense", "key=value"),
    ] {
        let mut args = base.to_vec();
        args.extend(["--set", set]);
        expect_exit_2(&args, &[needle]);
    }
    assert!(!Path::new(out).join("summary.json").exists());
    std::fs::remove_dir_all(dir).unwrap();
}
