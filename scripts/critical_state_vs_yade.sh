#!/usr/bin/env bash
# The critical state of 1000 spheres at mu = 0, 0.3, 0.5 and seeds 1, 2, 3, run until steady by
# the same rule in sandhom and in YADE 2023, side by side: docs/results/critical_state_vs_yade.md.
#   scripts/critical_state_vs_yade.sh [yade|sandhom|table|all]   (default all; OUT=out/critical_state)
# sandhom: `sandhom sweep` of scenes/critical_state_spheres.toml (triaxial compression, steady
# window 0.1, cap 0.8 of log axial strain), and of scenes/critical_state_shear_spheres.toml
# (simple shear at constant p, window 0.3, cap 4 of shear strain; sandhom only). YADE: scripts/peers/yade_rve_triax.py with the same
# grains, contact law and inertial number, stopping by scripts/peers/steady.py (the same rule,
# line for line) at the same cap (engineering strain 1 - e^-0.8). One thread each, one run at
# a time. Not part of CI (about two hours on this machine).
set -euo pipefail
cd "$(dirname "$0")/.."
STAGE="${1:-all}"
OUT="${OUT:-out/critical_state}"
PY=/usr/bin/python3   # Debian's, which has numpy beside yade
mkdir -p "$OUT/yade"
if [[ "$STAGE" == yade || "$STAGE" == all ]]; then
  command -v yade >/dev/null || { echo "installing yade (apt)" >&2; apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq yade >/dev/null; }
  for seed in 1 2 3; do
    for mu in 0 0.3 0.5; do
      csv="$OUT/yade/triax_linear_N1000_s${seed}_mu${mu}.csv"
      if [[ -f "${csv%.csv}.json" ]]; then echo "yade mu $mu seed $seed: done"; continue; fi
      echo "yade mu $mu seed $seed"
      OMP_NUM_THREADS=1 yade -n -j1 -x scripts/peers/yade_rve_triax.py N=1000 mu="$mu" seed="$seed" \
        epsmax=0.55067 steady=0.1 out="$OUT/yade" > "$OUT/yade/mu${mu}_s${seed}.log" 2>&1
    done
  done
fi
if [[ "$STAGE" == sandhom || "$STAGE" == all ]]; then
  cargo build --release --quiet
  ./target/release/sandhom sweep --scene scenes/critical_state_spheres.toml --out "$OUT/sandhom" --jobs 1
  # The same grains in simple shear at constant p (b = 1/2), which shears without end.
  ./target/release/sandhom sweep --scene scenes/critical_state_shear_spheres.toml --out "$OUT/sandhom_shear" --jobs 1
fi
if [[ "$STAGE" == table || "$STAGE" == all ]]; then
  $PY scripts/critical_state_table.py "$OUT" > docs/results/critical_state_vs_yade.md
  cat docs/results/critical_state_vs_yade.md
fi
