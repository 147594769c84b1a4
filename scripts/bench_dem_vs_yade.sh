#!/usr/bin/env bash
# Side-by-side DEM throughput: sandhom against YADE 2023 (Debian package `yade`) on the same
# periodic packing of monodisperse spheres (R = 1 mm, linear kn = E R, E = 1e8 Pa,
# kt/kn = 0.3, compaction at mu = 0 to 100 kPa, then triaxial loading at mu = 0.5), same
# thread count, in one run. Prints each JSON line and the ratios. Not part of CI.
#   scripts/bench_dem_vs_yade.sh [GRAINS] [THREADS] [sphere|hexapod]
# hexapod: sandhom's capsule hexapods (size 4 mm, aspect 0.2) against the same hexapods as
# YADE clumps of 25 spheres (scripts/peers/yade_clump_triax.py) on sandhom's packing,
# recompacted in YADE to 100 kPa, with sandhom's stiffness, mass and inertia; the ratio is
# per grain-step.
set -euo pipefail
cd "$(dirname "$0")/.."
N="${1:-1000}"
T="${2:-1}"
SHAPE="${3:-sphere}"
PEERS="${PEERS:-scripts/peers}"
OUT="${OUT:-out/bench_vs_yade}"
mkdir -p "$OUT"

if ! command -v yade >/dev/null; then
  echo "installing yade (apt)" >&2
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq yade >/dev/null
fi
cargo build --release --quiet

if [ "$SHAPE" = hexapod ]; then
  PACK="$OUT/packing_hexapod_$N.json"
  bench() {
    ./target/release/sandhom bench dem --shape hexapod --grains "$N" --threads "$T" --steps 2000 \
      --packing "$PACK"
  }
  echo "== sandhom, $N hexapods, $T thread(s)"
  bench | tee "$OUT/sandhom_hexapod.json"
  echo "== yade, $N hexapod clumps, $T thread(s)"
  # The grain (capsules, mass, inertia, stiffness) as the bench printed it.
  OMP_NUM_THREADS="$T" yade -n -j"$T" -x "$PEERS/yade_clump_triax.py" packing="$PACK" \
    grain="$OUT/sandhom_hexapod.json" steps=2000 out="$OUT" > "$OUT/yade_clumps.log" 2>&1
  cat "$OUT/yade_clumps.json"; echo
  echo "== sandhom again, after yade"
  bench | tee "$OUT/sandhom_hexapod_after.json"
  python3 - "$OUT/sandhom_hexapod.json" "$OUT/yade_clumps.json" "$OUT/sandhom_hexapod_after.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); y = json.load(open(sys.argv[2])); a = json.load(open(sys.argv[3]))
mean = 0.5 * (s["grain_steps_per_s"] + a["grain_steps_per_s"])
print(json.dumps({
    "grains": s["grains"], "threads": s["threads"], "shape": "hexapod",
    "sandhom_grain_steps_per_s": mean,
    "sandhom_before_after": [s["grain_steps_per_s"], a["grain_steps_per_s"]],
    "yade_clump_steps_per_s": y["clump_steps_per_s"],
    "ratio": mean / y["clump_steps_per_s"],
    "sandhom_contact_points": s["mean_contact_points"], "yade_sphere_contacts": y["sphere_contacts"],
    "sandhom_dt_s": s["dt_s"], "yade_dt_s": y["dt"],
}))
PY
  exit 0
fi

# sandhom runs before and after YADE (on the packing the first run made and saved), so a change of
# the machine's speed during the run shows as a difference between the two.
echo "== sandhom, $N spheres, $T thread(s)"
./target/release/sandhom bench dem --grains "$N" --threads "$T" --steps 20000 \
  --packing "$OUT/packing.json" | tee "$OUT/sandhom.json"

echo "== yade, $N spheres, $T thread(s) (triaxial to 1% axial strain)"
OMP_NUM_THREADS="$T" yade -n -j"$T" -x "$PEERS/yade_rve_triax.py" N="$N" mu=0.5 epsmax=0.01 out="$OUT/yade" > "$OUT/yade.log" 2>&1
YJSON=$(ls -t "$OUT"/yade/triax_*.json | head -n 1)
cat "$YJSON"
echo "== sandhom again, after yade"
./target/release/sandhom bench dem --grains "$N" --threads "$T" --steps 20000 \
  --packing "$OUT/packing.json" | tee "$OUT/sandhom_after.json"

python3 - "$OUT/sandhom.json" "$YJSON" "$OUT/sandhom_after.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); y = json.load(open(sys.argv[2])); a = json.load(open(sys.argv[3]))
mean = 0.5 * (s["grain_steps_per_s"] + a["grain_steps_per_s"])
print(json.dumps({
    "grains": s["grains"], "threads": s["threads"],
    "sandhom_grain_steps_per_s": mean,
    "sandhom_before_after": [s["grain_steps_per_s"], a["grain_steps_per_s"]],
    "yade_particle_steps_per_s": y["particle_steps_per_s"],
    "ratio": mean / y["particle_steps_per_s"],
    "sandhom_contacts_per_s": s["contacts_per_s"], "yade_contact_steps_per_s": y["contact_steps_per_s"],
    "sandhom_dt_s": s["dt_s"], "yade_dt_s": y["dt"],
}))
PY
