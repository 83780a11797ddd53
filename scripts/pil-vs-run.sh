#!/usr/bin/env bash
# One orbit (5400 s) of the default scenario: lockstep PIL (plant and controller processes
# over iceoryx2) against the in-process `dfac run`, alternating, 3 rounds, both writing
# telemetry.csv every frame. Prints the simulation-loop wall times (summary.json), their
# medians and ratio, and the PIL round trip per frame (plant's control task = send sensors +
# receive command, from timing.json). Usage: scripts/pil-vs-run.sh [SPIN_US=50]
set -euo pipefail
cd "$(dirname "$0")/.."
spin=${1:-50}
cargo build --release -q
out=$(mktemp -d)
for round in 1 2 3; do
  target/release/dfac run --duration 5400 --telemetry-every 1 --quiet --out "$out/run-$round" >/dev/null 2>&1 || true
  target/release/dfac pil --duration 5400 --telemetry-every 1 --spin-us "$spin" --quiet --out "$out/pil-$round" >/dev/null 2>&1 || true
done
python3 - "$out" "$spin" <<'PY'
import json, statistics, sys
out, spin = sys.argv[1], sys.argv[2]
w = lambda m, r: json.load(open(f"{out}/{m}-{r}/summary.json"))["wall_time_s"]
run = [w("run", r) for r in (1, 2, 3)]
pil = [w("pil", r) for r in (1, 2, 3)]
print(f"in-process run, loop wall s: {' '.join(f'{x:.3f}' for x in run)}  median {statistics.median(run):.3f}")
print(f"PIL (spin {spin} us), loop wall s: {' '.join(f'{x:.3f}' for x in pil)}  median {statistics.median(pil):.3f}")
print(f"ratio PIL / run (medians): {statistics.median(pil) / statistics.median(run):.2f}  (target <= 1.5)")
for r in (1, 2, 3):
    t = json.load(open(f"{out}/pil-{r}/timing.json"))["tasks"][0]["exec_wall"]
    print(f"round {r}: PIL round trip per frame (plant side) p50 {t['p50_ns']/1e3:.1f} us, p99 {t['p99_ns']/1e3:.1f} us, max {t['max_ns']/1e3:.1f} us")
PY
rm -rf "$out"
