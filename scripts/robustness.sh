#!/usr/bin/env bash
# Robustness table (issue 9): TABLE 1 worst margins of the default scenario (knowledge errors
# on) against scenarios/ideal-knowledge.toml (the plant is what the flight software believes),
# same seeds, side by side. Usage: scripts/robustness.sh [SEEDS="1 2 3 4 5"]
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=${1:-"1 2 3 4 5"}
cargo build --release -q
out=$(mktemp -d)
for seed in $seeds; do
  target/release/dfac run --quiet --telemetry-every 0 --seed "$seed" --out "$out/errors-$seed" >/dev/null 2>&1 || true
  target/release/dfac run --quiet --telemetry-every 0 --seed "$seed" --scenario scenarios/ideal-knowledge.toml \
    --out "$out/ideal-$seed" >/dev/null 2>&1 || true
done
python3 - "$out" $seeds <<'PY'
import json, sys
out, seeds = sys.argv[1], sys.argv[2:]
def worst(kind):
    """Worst margin per (variable, band) over axes and seeds; F0 RMS as its own band."""
    w, passes = {}, []
    for s in seeds:
        j = json.load(open(f"{out}/{kind}-{s}/summary.json"))
        passes.append(j["table1_pass"])
        for c in j["table1"]:
            k = (c["variable"], c["band"])
            w[k] = min(w.get(k, 1e9), c["margin_db"])
            if c["rms"]:
                r, b, _ = c["rms"]
                import math
                k = (c["variable"], "F0 RMS")
                w[k] = min(w.get(k, 1e9), 20 * math.log10(b / r))
    return w, passes
e, pe = worst("errors")
i, pi = worst("ideal")
print(f"seeds {' '.join(seeds)}: all met with knowledge errors: {all(pe)}; ideal knowledge: {all(pi)}")
print("| variable | band | worst margin, knowledge errors [dB] | worst margin, ideal knowledge [dB] | cost [dB] |")
print("|---|---|---|---|---|")
for k in sorted(e, key=lambda k: (["A", "OmegaDot", "DeltaOmega", "Q"].index(k[0]), k[1])):
    print(f"| {k[0]} | {k[1]} | {e[k]:+.1f} | {i[k]:+.1f} | {i[k] - e[k]:+.1f} |")
PY
rm -rf "$out"
