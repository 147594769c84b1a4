#!/usr/bin/env bash
# Installs what the tests need beyond the Rust toolchain on a fresh machine of this kind, and
# checks what it cannot install. Idempotent and quick once done: run it before every test run.
#
# - the Rerun CLI (PyPI rerun-sdk, the same version as the re_sdk crate) in a venv, so tests
#   can check recordings with the real `rerun rrd verify`; its path is
#   $SANDHOM_RERUN_VENV/bin/rerun (default ~/.cache/sandhom/rerun-venv).
set -euo pipefail

for tool in cargo rustfmt cargo-clippy python3; do
  command -v "$tool" >/dev/null || { echo "setup: $tool is missing" >&2; exit 1; }
done
echo "setup: $(cargo --version)"

RERUN_VERSION=0.36.3
VENV="${SANDHOM_RERUN_VENV:-$HOME/.cache/sandhom/rerun-venv}"
# The CLI's whole output is read before it is searched: a pipe closed early (grep -q,
# head) makes the rerun binary panic on the broken pipe.
rerun_version() { "$VENV/bin/rerun" --version 2>/dev/null || true; }
if [[ "$(rerun_version)" != *"$RERUN_VERSION"* ]]; then
  echo "setup: installing rerun-sdk==$RERUN_VERSION into $VENV (about 740 MB, a few minutes)"
  rm -rf "$VENV"
  mkdir -p "$(dirname "$VENV")"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check "rerun-sdk==$RERUN_VERSION"
fi
"$VENV/bin/rerun" analytics disable >/dev/null 2>&1 || true
version="$(rerun_version)"
echo "setup: ${version%%$'\n'*}"
