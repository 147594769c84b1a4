#!/usr/bin/env bash
# The MPM's speed with each kind of card, side by side in one run (issue: the fitted card is
# the product): the hand-written constants card (assets/materials/sand_mc30.toml) and the
# demo's fitted cards — Mohr–Coulomb, F (nonlinear_mc) and Drucker–Prager, each with the
# fitted elasticity curves, and F made b = 0.8 (below) — on the bench's column, at 1 and 2
# threads. Prints a Markdown table of particle-steps per second and each card's ratio to the
# constants card.
#
#   scripts/bench_mpm_cards.sh [DEMO_DIR] [GRID] [ROUNDS]
#
# DEMO_DIR (default out/demo) holds a `sandhom demo` run; it is made if its sweep is missing.
# The cards are fitted from its sweep into DEMO_DIR/cards/. Each round runs every card and
# thread count once, in turn, so the host's drift falls on all alike; the figure is the
# median over the rounds.
set -euo pipefail
cd "$(dirname "$0")/.."
demo=${1:-out/demo}
grid=${2:-32}
rounds=${3:-3}
bin=target/release/sandhom
cargo build --release --quiet
if [ ! -f "$demo/sweep/yield_points.csv" ]; then
    "$bin" demo --out "$demo"
fi
mkdir -p "$demo/cards"
cards=(assets/materials/sand_mc30.toml)
for model in mohr_coulomb nonlinear_mc drucker_prager; do
    "$bin" fit "$demo/sweep" --out "$demo/cards/$model.toml" --model "$model" >/dev/null
    cards+=("$demo/cards/$model.toml")
done
# F at b < 1, which spheres do not fit (their b is 1, Mohr-Coulomb) but interlocking grains
# do: the fitted F card with b = 0.8 and A rescaled to the same strength at the geometric
# mean of the sweep's pressures (tau = A p^b at p_ref).
python3 - "$demo/cards/nonlinear_mc.toml" "$demo/cards/nonlinear_mc_b08.toml" <<'PY'
import math, re, sys
text = open(sys.argv[1]).read()
lo, hi = map(float, re.search(r"pressure_range_pa = \[([^,]+), ([^\]]+)\]", text).groups())
a = float(re.search(r"(?m)^a = (\S+)", text).group(1))
b = float(re.search(r"(?m)^\[yield.nonlinear_mc\]\n(?:.*\n)*?exponent = (\S+)", text).group(1))
p_ref = math.sqrt(lo * hi)
a_new = a * p_ref ** (b - 0.8)
text = re.sub(r"(?m)^a = \S+", f"a = {a_new!r}", text)
text = re.sub(r"(?m)^(\[yield.nonlinear_mc\]\n(?:.*\n)*?exponent = )\S+", r"\g<1>0.8", text)
open(sys.argv[2], "w").write(text)
PY
cards+=("$demo/cards/nonlinear_mc_b08.toml")
results=$(mktemp)
for round in $(seq "$rounds"); do
    for threads in 1 2; do
        for card in "${cards[@]}"; do
            rate=$("$bin" bench mpm --grid "$grid" --threads "$threads" --material "$card" |
                python3 -c 'import json,sys; print(json.loads(sys.stdin.read())["particle_steps_per_s"])')
            echo "$card $threads $rate" >>"$results"
            echo "round $round, $threads thread(s), $card: $rate particle-steps/s" >&2
        done
    done
done
python3 - "$results" "$grid" <<'EOF'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
med = {}
for card, threads, rate in rows:
    med.setdefault((card, threads), []).append(float(rate))
med = {k: statistics.median(v) for k, v in med.items()}
cards = list(dict.fromkeys(r[0] for r in rows))
print(f"grid {sys.argv[2]}, median of {len(rows) // (2 * len(cards))} rounds")
print("| card | 1 thread | ratio | 2 threads | ratio |")
print("|---|---|---|---|---|")
for c in cards:
    cells = []
    for t in ("1", "2"):
        r = med[(c, t)]
        cells += [f"{r:.3e}", f"{r / med[(cards[0], t)]:.3f}"]
    print(f"| {c} | " + " | ".join(cells) + " |")
EOF
rm -f "$results"
