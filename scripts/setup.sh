#!/usr/bin/env bash
# Installs what the tests need beyond the Rust toolchain on a fresh machine of this kind, and
# checks what it cannot install. Idempotent: safe to run before every test run.
# Today the tests need only cargo with rustfmt and clippy; later stages add the rerun CLI
# (PyPI rerun-sdk, in a venv under target/) and Debian packages here.
set -euo pipefail

for tool in cargo rustfmt cargo-clippy; do
  command -v "$tool" >/dev/null || { echo "setup: $tool is missing (install the Rust toolchain with rustup)" >&2; exit 1; }
done
echo "setup: $(cargo --version)"
