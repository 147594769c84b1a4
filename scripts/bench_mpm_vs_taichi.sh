#!/usr/bin/env bash
# Side-by-side MPM throughput: sandhom against Taichi's CPU backend (PyPI `taichi`, in a venv
# this script makes) on the same column collapse (64^3 grid, 8 particles per cell, ~154k
# particles), same thread count, in one run. Prints both JSON lines and the ratio (sandhom's
# mean of a run before and after Taichi's, over Taichi's best repetition) and ratio_best
# (sandhom's best run over Taichi's best repetition). Not in CI.
#   scripts/bench_mpm_vs_taichi.sh [GRID] [THREADS]
set -euo pipefail
cd "$(dirname "$0")/.."
N="${1:-64}"
T="${2:-1}"
PEERS="${PEERS:-../shared/peers}"
VENV="${TAICHI_VENV:-$HOME/.cache/sandhom/taichi-venv}"
OUT="${OUT:-out/bench_vs_taichi}"
mkdir -p "$OUT"
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import taichi" 2>/dev/null; then
  echo "installing taichi into $VENV (pip)" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q taichi numpy
fi
cargo build --release --quiet
echo "== sandhom, grid $N^3, $T thread(s)"
./target/release/sandhom bench mpm --grid "$N" --particles-per-cell 8 --threads "$T" | tee "$OUT/sandhom.json"
echo "== taichi, grid $N^3, $T thread(s)"
"$VENV/bin/python" "$PEERS/taichi_sand3d.py" --mode bench --n "$N" --threads "$T" | tee "$OUT/taichi.log"
# sandhom again after Taichi: the machine's speed drifts within a run; the ratio uses the mean.
echo "== sandhom again, after taichi"
./target/release/sandhom bench mpm --grid "$N" --particles-per-cell 8 --threads "$T" | tee "$OUT/sandhom_after.json"
python3 - "$OUT/sandhom.json" "$OUT/taichi.log" "$OUT/sandhom_after.json" <<'PY'
import json, re, sys
s = json.load(open(sys.argv[1]))
after = json.load(open(sys.argv[3]))
both = [s["particle_steps_per_s"], after["particle_steps_per_s"]]
s["particle_steps_per_s"] = 0.5 * sum(both)
lines = open(sys.argv[2]).read().splitlines()
info = json.loads(next(l for l in lines if l.startswith("{")))
# The best of the timed repetitions ("rep r: ... -> X particle-substeps/s").
rates = [float(m.group(1)) for l in lines if (m := re.search(r"-> ([0-9.e+]+) particle-substeps/s", l))]
t = max(rates)
# The model name, with family and model (a VM may give only the vendor's name).
cpuinfo = {}
for l in open("/proc/cpuinfo"):
    k, _, v = l.partition(":")
    cpuinfo.setdefault(k.strip(), v.strip())
cpu = "%s (family %s, model %s)" % (cpuinfo.get("model name"), cpuinfo.get("cpu family"), cpuinfo.get("model"))
print(json.dumps({"grid": s["grid"], "threads": s["threads"], "cpu": cpu,
                  "vector_build": s.get("vector_build"), "sandhom_particles": s["particles"],
                  "taichi_particles": info["N"], "sandhom_particle_steps_per_s": s["particle_steps_per_s"],
                  "sandhom_before_after": both,
                  "taichi_particle_steps_per_s": t, "ratio": s["particle_steps_per_s"] / t,
                  # Each code's best repetition, as Taichi's figure is (its two 300-substep
                  # reps take 25 s each; sandhom's runs a few seconds, so more of the host's
                  # drift shows in their mean).
                  "ratio_best": max(both) / t}))
PY
