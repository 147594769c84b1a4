//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the sandhom binary with `args`.
pub fn sandhom(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sandhom"))
        .args(args)
        .output()
        .expect("run sandhom")
}

/// `sandhom mpm` on the shipped column collapse with the card `card` into `out`, then `extra`.
pub fn column(card: &str, out: &str, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "mpm",
        "--scene",
        "scenes/column_collapse.toml",
        "--material",
        card,
        "--out",
        out,
    ]
    .map(String::from)
    .to_vec();
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// A yield point: the test's confining pressure and s1, s2, s3.
pub type Row = (f64, [f64; 3]);

/// A yield_points.csv of `rows`, and an elastic.csv with a row of each kind, in `dir`.
pub fn sweep_files(dir: &Path, rows: &[Row]) {
    std::fs::create_dir_all(dir).unwrap();
    let mut y = sandhom::rve::records::YIELD_REQUIRED.join(",") + "\n";
    for (p, [s1, s2, s3]) in rows {
        // shape, friction, contact_law, pressure_pa, lode_target_deg, kind, s1, s2, s3, then
        // p, q, Lode angle, solid fraction.
        y += &format!(
            "sphere,0.5,linear,{p},-30,critical,{s1},{s2},{s3},{},1,0,0.6\n",
            (s1 + s2 + s3) / 3.0
        );
    }
    std::fs::write(dir.join("yield_points.csv"), y).unwrap();
    let mut e = sandhom::rve::records::ELASTIC_COLUMNS.join(",") + "\n";
    for kind in ["bulk", "shear_tangent"] {
        for (i, p) in [5e4, 1e5].iter().enumerate() {
            e += &format!(
                "sphere,0.5,linear,{kind},{},{p},1e7,{p}\n",
                1e-3 * (i + 1) as f64
            );
        }
    }
    std::fs::write(dir.join("elastic.csv"), e).unwrap();
}

/// A fresh, empty folder for test `name` of `group`, under the temporary folder and named by
/// the test process (so parallel test runs do not meet).
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandhom-{group}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Assert that `o` is exit 2 with a message naming each of `names`; the message. `case`
/// names the case in a failure.
pub fn exit_2_naming(o: &Output, names: &[&str], case: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{case}: {err}");
    for n in names {
        assert!(
            err.contains(n),
            "{case}: the message does not name {n:?}: {err}"
        );
    }
    err
}

/// The Rerun CLI installed by scripts/setup.sh (`SANDHOM_RERUN_VENV` overrides the venv).
pub fn rerun() -> PathBuf {
    let venv = std::env::var_os("SANDHOM_RERUN_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").expect("HOME")).join(".cache/sandhom/rerun-venv")
        });
    let exe = venv.join("bin/rerun");
    assert!(
        exe.exists(),
        "{} is missing: run scripts/setup.sh first",
        exe.display()
    );
    exe
}

/// The real Rerun CLI accepts `rrd` (`rerun rrd verify`) and its listing (`rerun rrd print`)
/// names every entity path of `paths`.
pub fn assert_recording(rrd: &std::path::Path, paths: &[&str]) {
    let run = |verb: &str| {
        std::process::Command::new(rerun())
            .args(["rrd", verb])
            .arg(rrd)
            .output()
            .expect("run the Rerun CLI")
    };
    let verify = run("verify");
    assert!(
        verify.status.success(),
        "rerun rrd verify {}: {}",
        rrd.display(),
        String::from_utf8_lossy(&verify.stderr)
    );
    let print = run("print");
    assert!(
        print.status.success(),
        "rerun rrd print {}: {}",
        rrd.display(),
        String::from_utf8_lossy(&print.stderr)
    );
    let listing = String::from_utf8_lossy(&print.stdout);
    for path in paths {
        assert!(listing.contains(path), "{path} missing from:\n{listing}");
    }
}
