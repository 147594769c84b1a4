//! Helpers shared by the integration tests.

use std::path::PathBuf;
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
