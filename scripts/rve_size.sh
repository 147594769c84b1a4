#!/usr/bin/env bash
# The RVE-size check of issue 39: the same true-triaxial compression (hexapods, mu = 0.8,
# confining p0 = 100 kPa, Lode -30 deg; the scene's path, true_triaxial_confined for the rod
# shapes) on packings of several sizes, each on three seeds, so the sweep's
# size is chosen from data (the friction angles and their spread over seeds).
#   scripts/rve_size.sh [--strain E] [--jobs N] [--shape S] [--friction MU] [--protocol P] [N ...]
# Defaults: strain 0.1 (the most a triaxial cell of 250 hexapods may flatten, rve::protocol),
# sizes 250 500 1000 2000. Writes out/rve_size/<shape>_<protocol or scene>_e<E>/n<N>/ (sweeps, resumable)
# and the table.md beside them (scripts/rve_size_table.py).
set -euo pipefail
cd "$(dirname "$0")/.."
STRAIN=0.1; JOBS="${JOBS:-$(nproc)}"; SHAPE=hexapod; MU=0.8; SIZES=(); PROTOCOL=()
while [ $# -gt 0 ]; do
  case "$1" in
    --strain) STRAIN="$2"; shift ;;
    --jobs) JOBS="$2"; shift ;;
    --shape) SHAPE="$2"; shift ;;
    --friction) MU="$2"; shift ;;
    --protocol) PROTOCOL=(--set "test.protocol=$2"); shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    -*) echo "rve_size.sh: unknown option $1" >&2; exit 2 ;;
    *) SIZES+=("$1") ;;
  esac
  shift
done
[ ${#SIZES[@]} -gt 0 ] || SIZES=(250 500 1000 2000)
TAG="${PROTOCOL[1]:-scene}"; TAG="${TAG#test.protocol=}"
OUT="${OUT:-out/rve_size/${SHAPE}_${TAG}_e${STRAIN}}"
mkdir -p "$OUT"
cargo build --release --quiet
PY=python3
[ -x /usr/bin/python3 ] && PY=/usr/bin/python3
for n in "${SIZES[@]}"; do
  t0=$(date +%s)
  # A size whose tests fail is reported and the next one runs (the table shows what finished).
  ./target/release/sandhom sweep --scene "scenes/yield_surface_${SHAPE}.toml" \
    --set "grains=$n" --set "friction=$MU" --set "sweep.frictions=[$MU]" \
    --set 'sweep.pressures_pa=[1e5]' --set 'sweep.lode_deg=[-30]' \
    --set 'sweep.seeds=[1,2,3]' --set sweep.bulk=false --set "test.max_strain=$STRAIN" \
    "${PROTOCOL[@]}" --jobs "$JOBS" --out "$OUT/n$n" \
    || echo "rve_size.sh: $n grains: some tests failed (see above)" | tee -a "$OUT/times.txt" >&2
  echo "rve_size.sh: $n grains in $(( $(date +%s) - t0 )) s" | tee -a "$OUT/times.txt" >&2
done
"$PY" scripts/rve_size_table.py "$OUT" "$OUT/table.md"
