//! `sandhom mass` and `sandhom demo` as a user runs them: JSON keys, values, and a clear
//! message with exit code 2 for every kind of bad input.

use crate::common::sandhom;
use std::path::{Path, PathBuf};

fn json(args: &[&str]) -> serde_json::Value {
    let out = sandhom(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandhom-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Run `mass` on an OBJ with `text` and return (exit code, stderr).
fn bad_obj(name: &str, text: &str, extra: &[&str]) -> (i32, String) {
    let path = scratch("bad").join(name);
    std::fs::write(&path, text).unwrap();
    let p = path.to_str().unwrap();
    let mut args = vec!["mass", p];
    args.extend_from_slice(extra);
    let out = sandhom(&args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code().unwrap_or(-1), err)
}

const TETRA_V: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";

#[test]
fn mass_json_has_the_documented_keys() {
    let v = json(&[
        "mass",
        "sphere",
        "--radius",
        "0.002",
        "--density",
        "1000",
        "--json",
    ]);
    for key in [
        "volume_m3",
        "centroid_m",
        "inertia_kgm2",
        "principal_moments_kgm2",
        "second_moment_kgm2",
        "equivalent_radius_m",
        "density_kgm3",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    let vol = v["volume_m3"].as_f64().unwrap();
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 8e-9;
    assert!((vol - exact).abs() < 1e-15 * exact);
    let m = 1000.0 * exact;
    let j = v["inertia_kgm2"][1][1].as_f64().unwrap();
    assert!((j - 0.4 * m * 4e-6).abs() < 1e-14 * j);
    assert_eq!(v["density_kgm3"].as_f64(), Some(1000.0));
}

#[test]
fn shipped_hexapod_mesh_matches_the_capsule_hexapod() {
    let mesh = json(&["mass", "assets/hexapod.obj", "--size", "0.004", "--json"]);
    let rods = json(&["mass", "hexapod", "--size", "0.004", "--json"]);
    let (a, b) = (
        mesh["volume_m3"].as_f64().unwrap(),
        rods["volume_m3"].as_f64().unwrap(),
    );
    // The asset is a 48-cell mesh: its faceting error is about (160/48)^2 * 5e-4 ~ 5e-3.
    assert!((a - b).abs() < 1e-2 * b, "{a} vs {b}");
    assert!(a < b, "an inscribed mesh is smaller than the solid");
}

#[test]
fn missing_file_is_exit_2() {
    let out = sandhom(&["mass", "no/such/grain.obj"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no/such/grain.obj") && err.contains("cannot read"),
        "{err}"
    );
}

#[test]
fn unreadable_obj_is_exit_2() {
    let (code, err) = bad_obj("garbage.obj", "v 0 0 zero\nf 1 2 3\n", &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("garbage.obj") && err.contains("not a valid OBJ"),
        "{err}"
    );
}

#[test]
fn open_mesh_is_exit_2() {
    let (code, err) = bad_obj(
        "open.obj",
        &format!("{TETRA_V}f 1 3 2\nf 1 2 4\nf 1 4 3\n"),
        &[],
    );
    assert_eq!(code, 2);
    assert!(
        err.contains("open.obj") && err.contains("not closed"),
        "{err}"
    );
}

#[test]
fn non_manifold_edge_is_exit_2() {
    // A tetrahedron with one face doubled: that face's edges have three triangles.
    let text = format!("{TETRA_V}f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\nf 2 3 4\n");
    let (code, err) = bad_obj("fin.obj", &text, &[]);
    assert_eq!(code, 2);
    assert!(
        err.contains("fin.obj") && err.contains("not manifold"),
        "{err}"
    );
}

#[test]
fn non_manifold_vertex_is_exit_2() {
    // Two tetrahedra sharing only vertex 1.
    let text = format!(
        "{TETRA_V}v -1 0 0\nv 0 -1 0\nv 0 0 -1\n\
         f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n\
         f 1 6 5\nf 1 5 7\nf 1 7 6\nf 5 6 7\n"
    );
    let (code, err) = bad_obj("bowtie.obj", &text, &[]);
    assert_eq!(code, 2);
    assert!(
        err.contains("bowtie.obj") && err.contains("at vertex 0"),
        "{err}"
    );
}

#[test]
fn inconsistent_orientation_is_exit_2() {
    let (code, err) = bad_obj(
        "flipped-face.obj",
        &format!("{TETRA_V}f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 4 3\n"),
        &[],
    );
    assert_eq!(code, 2);
    assert!(err.contains("inconsistent orientation"), "{err}");
}

#[test]
fn inward_mesh_is_exit_2() {
    let (code, err) = bad_obj(
        "inward.obj",
        &format!("{TETRA_V}f 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n"),
        &[],
    );
    assert_eq!(code, 2);
    assert!(err.contains("inward") && err.contains("negative"), "{err}");
}

#[test]
fn degenerate_triangle_is_exit_2() {
    // A closed, oriented mesh with a sliver: vertex 5 lies on the edge 2-3.
    let text = format!(
        "{TETRA_V}v 0.5 0.5 0\nf 1 3 5\nf 1 5 2\nf 5 3 4\nf 2 5 4\nf 1 2 4\nf 1 4 3\nf 2 5 3\n"
    );
    let (code, err) = bad_obj("sliver.obj", &text, &[]);
    assert_eq!(code, 2);
    assert!(err.contains("degenerate"), "{err}");
}

#[test]
fn zero_volume_is_exit_2() {
    // A closed, consistently oriented surface that encloses nothing: a flat double triangle
    // would be degenerate-free but not closed, so use two tetrahedra of opposite orientation
    // joined at no point: volumes cancel.
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 5 0 0\nv 6 0 0\nv 5 1 0\nv 5 0 1\n\
                f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n\
                f 5 6 7\nf 5 8 6\nf 5 7 8\nf 6 8 7\n";
    let (code, err) = bad_obj("nothing.obj", text, &[]);
    assert_eq!(code, 2);
    assert!(
        err.contains("volume is") && err.contains("positive volume"),
        "{err}"
    );
}

#[test]
fn bad_numbers_are_exit_2() {
    for (args, needle) in [
        (vec!["mass", "sphere", "--density", "-5"], "density"),
        (vec!["mass", "sphere", "--radius", "0"], "radius"),
        (vec!["mass", "hexapod", "--size", "0"], "size"),
        (vec!["mass", "dolos", "--size", "-1e-3"], "size"),
        (vec!["mass", "dodecafang", "--aspect", "NaN"], "aspect"),
        (vec!["mass", "assets/dolos.obj", "--size", "0"], "size"),
        (
            vec!["mass", "assets/dolos.obj", "--density", "0"],
            "density",
        ),
        (vec!["mass", "sphere", "--size", "1"], "--size"),
        (vec!["mass", "hexapod", "--radius", "1"], "--radius"),
        (vec!["mass", "cube"], "unknown shape"),
        (vec!["mass", "sphere", "--radius", "abc"], "abc"),
        // Out of range, where they printed NaN or 0 with exit 0 (or clamped the cells).
        (
            vec!["mass", "hexapod", "--size", "1e300"],
            "size (m) must be in [1e-7, 1e3] m",
        ),
        (
            vec!["mass", "sphere", "--radius", "1e-200"],
            "radius (m) must be in [1e-7, 1e3] m",
        ),
        (vec!["mass", "sphere", "--density", "1e-300"], "density"),
        (
            vec!["mass", "hexapod", "--cells", "4"],
            "cells must be 16 to 1024",
        ),
        (
            vec!["mass", "hexapod", "--cells", "100000"],
            "cells must be 16 to 1024",
        ),
    ] {
        let out = sandhom(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn demo_writes_grains_json() {
    let dir = scratch("demo");
    let out = sandhom(&["demo", "--grains-only", "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("grains.json")).unwrap()).unwrap();
    let names: Vec<&str> = doc["grains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["sphere", "hexapod", "dolos", "dodecafang"]);
    for g in doc["grains"].as_array().unwrap() {
        assert!(g["mass"]["volume_m3"].as_f64().unwrap() > 0.0);
        let obj = dir.join(g["render_mesh"].as_str().unwrap());
        sandhom::grain::obj::read_obj(Path::new(&obj)).unwrap();
    }
    std::fs::remove_dir_all(dir).unwrap();
}
