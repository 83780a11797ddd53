#!/usr/bin/env bash
# The accuracy gate of the fine model's speed levers (issue 22): every TABLE 1 cell's margin of
# the default scenario against scenarios/exact.toml (every lever at its exact setting), seeds
# 1-5, whole 24 h runs, same seeds side by side. Fails unless every cell is within 0.3 dB and
# every run's verdict (and every cell's pass) is the same.
# GATE_REFERENCE=FILE compares against another overlay instead (e.g. one lever alone, or a
# setting whose physics differs only in the last bits: the closed loop's own spread).
# Usage: scripts/accuracy-gate.sh [SEEDS="1 2 3 4 5"]
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=${1:-"1 2 3 4 5"}
reference=${GATE_REFERENCE:-scenarios/exact.toml}
cargo build --release -q
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for seed in $seeds; do
  # exit 1 is a verdict (a missed cell), not a failure of the run: the comparison judges it.
  target/release/dfac run --quiet --telemetry-every 0 --seed "$seed" --out "$out/default-$seed" >/dev/null 2>&1 || true
  target/release/dfac run --quiet --telemetry-every 0 --seed "$seed" --scenario "$reference" \
    --out "$out/exact-$seed" >/dev/null 2>&1 || true
done
python3 - "$out" $seeds <<'PY'
import json, math, sys
out, seeds = sys.argv[1], sys.argv[2:]
def cells(kind, s):
    j = json.load(open(f"{out}/{kind}-{s}/summary.json"))
    c = {}
    for x in j["table1"]:
        c[(x["variable"], x["axis"], x["band"])] = (x["margin_db"], x["pass"])
        if x["rms"]:
            r, b, ok = x["rms"]
            c[(x["variable"], x["axis"], "F0 RMS")] = (20 * math.log10(b / r), ok)
    return j["table1_pass"], j["command_hash"], c
worst, ok = {}, True
for s in seeds:
    pd, hd, d = cells("default", s)
    pe, he, e = cells("exact", s)
    if pd != pe or d.keys() != e.keys():
        ok = False
        print(f"seed {s}: verdict {pd} (default) vs {pe} (exact)")
    for k in e:
        delta = d[k][0] - e[k][0]
        if d[k][1] != e[k][1]:
            ok = False
            print(f"seed {s}: {k} passes {d[k][1]} (default) vs {e[k][1]} (exact)")
        v, a, band = k
        w = worst.setdefault((v, band), [0.0, 0.0, 1e9])
        w[0] = max(w[0], abs(delta))
        w[1] = delta if abs(delta) >= abs(w[1]) else w[1]
        w[2] = min(w[2], e[k][0])
print(f"seeds {' '.join(seeds)}, 24 h: verdicts the same: {ok}")
print("| variable | band | worst margin, exact [dB] | largest margin change, default - exact [dB] |")
print("|---|---|---|---|")
order = ["A", "OmegaDot", "DeltaOmega", "Q"]
for k in sorted(worst, key=lambda k: (order.index(k[0]) if k[0] in order else 9, k[1])):
    print(f"| {k[0]} | {k[1]} | {worst[k][2]:+.2f} | {worst[k][1]:+.4f} |")
big = max(w[0] for w in worst.values())
print(f"largest |change| over every cell, axis and seed: {big:.4f} dB (gate: 0.3 dB)")
sys.exit(0 if ok and big <= 0.3 else 1)
PY
