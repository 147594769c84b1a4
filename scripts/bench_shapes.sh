#!/usr/bin/env bash
# DEM throughput of the four built-in shapes, side by side in one run: `sandhom bench dem` on
# dense periodic packings of 1,000 grains at 100 kPa (sphere, hexapod, dolos, dodecafang),
# at 1 and 2 threads, each build given run in turn for ROUNDS rounds (so a change of the
# machine's speed shows in all of them alike). Prints a Markdown table of the medians
# (grain-steps per second) and each shape's rate over the sphere's. Not part of CI.
#   scripts/bench_shapes.sh [BIN ...]       (default: ./target/release/sandhom, built first)
#   BEFORE=REV scripts/bench_shapes.sh      (also builds REV in a worktree and runs it first)
# Environment: GRAINS (1000), STEPS (2000), ROUNDS (3), THREADS ("1 2"), OUT (out/bench).
set -euo pipefail
cd "$(dirname "$0")/.."
GRAINS="${GRAINS:-1000}"
STEPS="${STEPS:-2000}"
ROUNDS="${ROUNDS:-3}"
THREADS="${THREADS:-1 2}"
OUT="${OUT:-out/bench}"
mkdir -p "$OUT"
BINS=("$@")
if [ ${#BINS[@]} -eq 0 ]; then
  cargo build --release --quiet
  BINS=(./target/release/sandhom)
  if [ -n "${BEFORE:-}" ]; then
    WT="$OUT/before_$BEFORE"
    [ -d "$WT" ] || git worktree add --detach "$WT" "$BEFORE" >/dev/null
    (cd "$WT" && cargo build --release --quiet)
    BINS=("$WT/target/release/sandhom" ./target/release/sandhom)
  fi
fi
LOG="$OUT/bench_shapes.jsonl"
: > "$LOG"
for shape in sphere hexapod dolos dodecafang; do
  pack="$OUT/${shape}_$GRAINS.json"
  # The packing is made once (by the first build) and loaded by every run after.
  for t in $THREADS; do
    for r in $(seq "$ROUNDS"); do
      for b in "${BINS[@]}"; do
        line=$("$b" bench dem --shape "$shape" --grains "$GRAINS" --threads "$t" --steps "$STEPS" \
          --packing "$pack" 2>/dev/null)
        echo "{\"bin\": \"$b\", \"round\": $r, \"result\": $line}" >> "$LOG"
        echo "$shape $t thread(s), round $r, $b: $(echo "$line" | python3 -c 'import json,sys; print("%.3e" % json.load(sys.stdin)["grain_steps_per_s"])')" >&2
      done
    done
  done
done
python3 - "$LOG" <<'PY'
import json, sys, statistics, collections
rows = [json.loads(l) for l in open(sys.argv[1])]
rate = collections.defaultdict(list)
for r in rows:
    d = r["result"]
    rate[(r["bin"], d["shape"], d["threads"])].append(d["grain_steps_per_s"])
bins = list(dict.fromkeys(r["bin"] for r in rows))
threads = sorted({k[2] for k in rate})
shapes = ["sphere", "hexapod", "dolos", "dodecafang"]
med = {k: statistics.median(v) for k, v in rate.items()}
head = "| shape | threads | " + " | ".join(bins) + " | / sphere (last) |"
print(head)
print("|" + "---|" * (head.count("|") - 1))
for s in shapes:
    for t in threads:
        cells = ["%.3e" % med[(b, s, t)] if (b, s, t) in med else "" for b in bins]
        last = med.get((bins[-1], s, t)); sph = med.get((bins[-1], "sphere", t))
        ratio = "1/%.1f" % (sph / last) if last and sph else ""
        print("| %s | %d | %s | %s |" % (s, t, " | ".join(cells), ratio))
for b in bins:
    for s in shapes:
        one, two = med.get((b, s, 1)), med.get((b, s, 2))
        if one and two:
            print("%s %s: 2 threads / 1 thread = %.2f" % (b, s, two / one))
PY
