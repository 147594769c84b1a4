//! Helpers shared by the integration tests.

use std::path::PathBuf;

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
