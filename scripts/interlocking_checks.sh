#!/usr/bin/env bash
# The checks behind the sweeps of interlocking grains (issue 39), regenerated from nothing into
# docs/results/interlocking_checks.md (about 50 minutes on 2 cores; resumable):
#   1. RVE size: hexapods, mu = 0.8, confined true-triaxial compression at p0 = 100 kPa,
#      250 / 500 / 1000 / 2000 grains, three seeds each (scripts/rve_size.sh);
#   2. friction: the same at mu = 0 and 0.3, 250 grains;
#   3. contact stiffness: the same at E = 1e9 Pa (ten times the scene's), 250 grains;
#   4. the constant-p path (true_triaxial), 250 and 500 grains: it must pull the packing.
#   scripts/interlocking_checks.sh [--jobs N]
set -euo pipefail
cd "$(dirname "$0")/.."
ARGS=("$@")
DOC=docs/results/interlocking_checks.md
R=out/rve_size
bash scripts/rve_size.sh "${ARGS[@]}"
bash scripts/rve_size.sh "${ARGS[@]}" --friction 0.0 250
bash scripts/rve_size.sh "${ARGS[@]}" --friction 0.3 250
OUT=$R/hexapod_scene_mu0.8_E1e9_e0.1 bash scripts/rve_size.sh "${ARGS[@]}" \
  --set contact.youngs_pa=1e9 250
bash scripts/rve_size.sh "${ARGS[@]}" --protocol true_triaxial 250 500
{
  echo "# Checks for the sweeps of interlocking grains"
  echo
  echo "Made by \`scripts/interlocking_checks.sh\` ($(./target/release/sandhom --version)," \
    "$(git rev-parse --short HEAD 2>/dev/null || echo 'no git')); each table by" \
    "\`scripts/rve_size_table.py\` from the tests' summaries. What they say:" \
    "docs/results/interlocking.md."
  for d in hexapod_scene_mu0.8_e0.1 hexapod_scene_mu0.0_e0.1 hexapod_scene_mu0.3_e0.1 \
           hexapod_scene_mu0.8_E1e9_e0.1 hexapod_true_triaxial_mu0.8_e0.1; do
    echo
    case "$d" in
      *E1e9*) echo "## Contact stiffness E = 1e9 Pa (the scene's: 1e8)" ;;
      *true_triaxial_*) echo "## At constant p (true_triaxial): the servo pulls" ;;
      hexapod_scene_mu0.8_e0.1) echo "## RVE size" ;;
      *) echo "## Friction ${d#hexapod_scene_mu}" | sed 's/_e0.1$//' ;;
    esac
    echo
    sed -n '3,$p' "$R/$d/table.md"
  done
} > "$DOC"
echo "interlocking_checks.sh: wrote $DOC" >&2
