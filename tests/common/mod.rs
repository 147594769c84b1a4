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
