#!/usr/bin/env bash
# The RVE-size check of issue 39: one true-triaxial compression (by default hexapods, mu = 0.8,
# p0 = 100 kPa, Lode -30 deg, on the scene's path: true_triaxial_confined for the rod shapes)
# on packings of several sizes, each on three seeds, so a sweep's size is chosen from data (the
# stress ratios and friction angles and their spread over seeds).
#   scripts/rve_size.sh [--strain E] [--jobs N] [--shape S] [--friction MU] [--protocol P]
#                       [--seeds LIST] [--set KEY=VALUE]... [N ...]
# Defaults: strain 0.1 (the most a triaxial cell of 250 hexapods may flatten, rve::protocol),
# seeds [1,2,3], sizes 250 500 1000 2000. Writes $OUT/n<N>/ (sweeps, resumable; OUT defaults
# to out/rve_size/<shape>_<protocol or scene>_mu<MU>_e<E>) and $OUT/table.md
# (scripts/rve_size_table.py). A size whose tests fail is reported and the next one runs.
set -euo pipefail
cd "$(dirname "$0")/.."
STRAIN=0.1; JOBS="${JOBS:-$(nproc)}"; SHAPE=hexapod; MU=0.8; SEEDS='[1,2,3]'
SIZES=(); SETS=(); TAG=scene
while [ $# -gt 0 ]; do
  case "$1" in
    --strain) STRAIN="$2"; shift ;;
    --jobs) JOBS="$2"; shift ;;
    --shape) SHAPE="$2"; shift ;;
    --friction) MU="$2"; shift ;;
    --seeds) SEEDS="$2"; shift ;;
    --protocol) SETS+=(--set "test.protocol=$2"); TAG="$2"; shift ;;
    --set) SETS+=(--set "$2"); shift ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    -*) echo "rve_size.sh: unknown option $1" >&2; exit 2 ;;
    *) SIZES+=("$1") ;;
  esac
  shift
done
[ ${#SIZES[@]} -gt 0 ] || SIZES=(250 500 1000 2000)
OUT="${OUT:-out/rve_size/${SHAPE}_${TAG}_mu${MU}_e${STRAIN}}"
mkdir -p "$OUT"
cargo build --release --quiet
PY=python3
[ -x /usr/bin/python3 ] && PY=/usr/bin/python3
for n in "${SIZES[@]}"; do
  t0=$(date +%s)
  ./target/release/sandhom sweep --scene "scenes/yield_surface_${SHAPE}.toml" \
    --set "grains=$n" --set "friction=$MU" --set "sweep.frictions=[$MU]" \
    --set 'sweep.pressures_pa=[1e5]' --set 'sweep.lode_deg=[-30]' \
    --set "sweep.seeds=$SEEDS" --set sweep.bulk=false --set "test.max_strain=$STRAIN" \
    "${SETS[@]}" --jobs "$JOBS" --out "$OUT/n$n" \
    || echo "rve_size.sh: $n grains: some tests failed (see above)" | tee -a "$OUT/times.txt" >&2
  echo "rve_size.sh: $n grains in $(( $(date +%s) - t0 )) s" | tee -a "$OUT/times.txt" >&2
done
"$PY" scripts/rve_size_table.py "$OUT" "$OUT/table.md"
