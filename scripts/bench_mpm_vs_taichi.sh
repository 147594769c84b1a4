#!/usr/bin/env bash
# Side-by-side MPM throughput: sandhom against Taichi's CPU backend (PyPI `taichi`, in a venv
# this script makes) on the same column collapse (64^3 grid, 8 particles per cell, ~154k
# particles), same thread count, in one run. Each sandhom run repeats the 300-step bench for
# WINDOW_S seconds (default 48/THREADS, about the length of one of Taichi's 300-substep
# repetitions here), so that both codes' figures average the host's drift over windows of
# the same length. Prints both JSON lines and the ratio (the mean of sandhom's run before and
# after Taichi's, over Taichi's best repetition), ratio_best (sandhom's better run over
# Taichi's best repetition: the same statistic on both sides), ratio_first_rep (the mean
# of each run's first 300-step repetition, the short window earlier versions used) and
# sandhom_round_trip_ns (each window's median thread-to-thread round trip, which moves the
# 2-thread figures on a host that moves its vCPUs). With the demo's fitted card at CARD
# (default out/demo/sand_demo.toml, made by `sandhom demo`; skipped if absent), sandhom runs
# the same column once more with that card and the line also holds ratio_card: what
# sandhom's own output runs at against Taichi's best. Not in CI.
#   scripts/bench_mpm_vs_taichi.sh [GRID] [THREADS]
set -euo pipefail
cd "$(dirname "$0")/.."
N="${1:-64}"
T="${2:-1}"
WINDOW_S="${WINDOW_S:-$((48 / T))}"
PEERS="${PEERS:-scripts/peers}"
VENV="${TAICHI_VENV:-$HOME/.cache/sandhom/taichi-venv}"
OUT="${OUT:-out/bench_vs_taichi}"
mkdir -p "$OUT"
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import taichi" 2>/dev/null; then
  echo "installing taichi into $VENV (pip)" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q taichi numpy
fi
cargo build --release --quiet
CARD="${CARD:-out/demo/sand_demo.toml}"
# One window of sandhom runs, its JSON line to $1 (further arguments go to the bench).
sandhom_window() {
  local out="$1"
  shift
  ./target/release/sandhom bench mpm --grid "$N" --particles-per-cell 8 --threads "$T" \
    --min-seconds "$WINDOW_S" "$@" | tee "$out"
}
echo "== sandhom, grid $N^3, $T thread(s)"
sandhom_window "$OUT/sandhom.json"
echo "== taichi, grid $N^3, $T thread(s)"
"$VENV/bin/python" "$PEERS/taichi_sand3d.py" --mode bench --n "$N" --threads "$T" | tee "$OUT/taichi.log"
# sandhom again after Taichi: the machine's speed drifts within minutes; the ratio uses the mean.
echo "== sandhom again, after taichi"
sandhom_window "$OUT/sandhom_after.json"
rm -f "$OUT/sandhom_card.json"
if [ -f "$CARD" ]; then
  echo "== sandhom with the fitted card $CARD"
  sandhom_window "$OUT/sandhom_card.json" --material "$CARD"
else
  echo "== no card at $CARD (run sandhom demo): ratio_card left out" >&2
fi
python3 - "$OUT/sandhom.json" "$OUT/taichi.log" "$OUT/sandhom_after.json" "$OUT/sandhom_card.json" <<'PY'
import json, os, re, statistics, sys
s = json.load(open(sys.argv[1]))
after = json.load(open(sys.argv[3]))
card = json.load(open(sys.argv[4])) if os.path.exists(sys.argv[4]) else None
both = [s["particle_steps_per_s"], after["particle_steps_per_s"]]
first = [s["rep_particle_steps_per_s"][0], after["rep_particle_steps_per_s"][0]]
s["particle_steps_per_s"] = 0.5 * sum(both)
lines = open(sys.argv[2]).read().splitlines()
info = json.loads(next(l for l in lines if l.startswith("{")))
# The best of the timed repetitions ("rep r: ... -> X particle-substeps/s").
reps = [m for l in lines if (m := re.search(r"in ([0-9.]+) s -> ([0-9.e+]+) particle-substeps/s", l))]
rates = [float(m.group(2)) for m in reps]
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
                  "sandhom_window_s": [s["wall_s"], after["wall_s"]],
                  "sandhom_reps": [s["reps"], after["reps"]],
                  "taichi_rep_s": [float(m.group(1)) for m in reps],
                  "taichi_particle_steps_per_s": t, "ratio": s["particle_steps_per_s"] / t,
                  # Each code's better window, as Taichi's figure is.
                  "ratio_best": max(both) / t,
                  "ratio_first_rep": 0.5 * sum(first) / t,
                  # sandhom with the demo's fitted card (elasticity curves) against the same.
                  "card": card and card["material"],
                  "sandhom_card_particle_steps_per_s": card and card["particle_steps_per_s"],
                  "ratio_card": card and card["particle_steps_per_s"] / t,
                  # The median round trip between sandhom's threads in each window
                  # (`core_round_trip_ns`; none at 1 thread): the host's placement of them.
                  "sandhom_round_trip_ns": [statistics.median(w["core_round_trip_ns"])
                                            if w.get("core_round_trip_ns") else None
                                            for w in (s, after)]}))
PY
