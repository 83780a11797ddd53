#!/usr/bin/env bash
# Campaign throughput and per-run overhead, side by side in one invocation:
# - the first N runs of campaigns/dispersions.toml (6 h each) with 1 worker, then with 2,
#   alternated over ROUNDS rounds: runs per hour and the 2-worker scaling (median of rounds);
# - per-run overhead beyond the simulation loop: each campaign run's wall time (simulation,
#   analysis, row; results.csv `wall_time_s`, 1 worker) against its own loop's
#   (`loop_wall_time_s`, the same run at the same moment), the median over runs of the ratio;
#   for a build whose rows have no loop time, against the loop wall time of the same scenario
#   run by `dfac campaign rerun --telemetry-every 0` (summary.json `wall_time_s`);
# - results.csv and results.parquet sizes of the 2-worker campaign.
# With CAMPAIGN_BENCH_OLD=/path/to/an/older/dfac, that build runs the same campaigns in the same
# rounds, interleaved (its own figures printed after this tree's).
# Usage: scripts/campaign-bench.sh [N=8] [ROUNDS=2]
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-8}
rounds=${2:-2}
cargo build --release -q
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# The bench campaign: dispersions.toml limited to N runs (same draws for the first N indices),
# no run folder retained (with k worst kept, the first k runs of a campaign each write a full
# folder while the ranking fills: that is the retention's cost, not a run's).
sed -e "s/^runs = 100/runs = $n/" -e "s/^retain_worst = [0-9]*/retain_worst = 0/" \
    campaigns/dispersions.toml > "$out/bench.toml"
grep -q "^runs = $n" "$out/bench.toml" && grep -q "^retain_worst = 0" "$out/bench.toml"
declare -A bin=([new]=$PWD/target/release/dfac)
tags=(new)
if [[ -n ${CAMPAIGN_BENCH_OLD:-} ]]; then
  bin[old]=$CAMPAIGN_BENCH_OLD
  tags+=(old)
fi
declare -A wall
for r in $(seq 1 "$rounds"); do
  for tag in "${tags[@]}"; do
    for jobs in 1 2; do
      t0=$(date +%s.%N)
      "${bin[$tag]}" campaign "$out/bench.toml" --jobs "$jobs" --quiet --out "$out/$tag-c$jobs-$r" >/dev/null
      t1=$(date +%s.%N)
      wall[$tag$jobs]+="$(python3 -c "print($t1-$t0)") "
    done
    # The simulation loop alone, same scenario as index 0 (rerun writes its full folder).
    "${bin[$tag]}" campaign rerun "$out/bench.toml" --index 0 --telemetry-every 0 --quiet \
      --out "$out/$tag-rerun-$r" >/dev/null 2>&1 || true
  done
done
for tag in "${tags[@]}"; do
python3 - "$out" "$n" "$rounds" "${wall[${tag}1]}" "${wall[${tag}2]}" "$tag" "${bin[$tag]}" <<'PY'
import csv, json, os, statistics, sys
out, n, rounds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
w1 = [float(x) for x in sys.argv[4].split()]
w2 = [float(x) for x in sys.argv[5].split()]
tag, binary = sys.argv[6], sys.argv[7]
m1, m2 = statistics.median(w1), statistics.median(w2)
print(f"== {tag} ({binary})")
print(f"campaign of {n} x 6 h runs, {rounds} rounds (wall s): 1 worker {w1}, 2 workers {w2}")
print(f"runs per hour: 1 worker {3600 * n / m1:.0f}, 2 workers {3600 * n / m2:.0f}; scaling x{m1 / m2:.2f}")
# Per-run overhead: row wall time (1 worker) against its own loop's, or else the loop wall
# time of index 0's rerun.
rows, own = [], []
for r in range(1, rounds + 1):
    with open(os.path.join(out, f"{tag}-c1-{r}", "results.csv")) as f:
        for x in csv.DictReader(f):
            rows.append(float(x["wall_time_s"]))
            if x.get("loop_wall_time_s"):
                own.append(float(x["wall_time_s"]) / float(x["loop_wall_time_s"]) - 1)
if own:
    print(f"per run (1 worker), against its own loop: overhead median {100 * statistics.median(own):.1f} %"
          f" (quartiles {100 * statistics.quantiles(own, n=4)[0]:.1f} .. {100 * statistics.quantiles(own, n=4)[2]:.1f} %,"
          f" {len(own)} runs)")
loops = []
for r in range(1, rounds + 1):
    for root, _, files in os.walk(os.path.join(out, f"{tag}-rerun-{r}")):
        if "summary.json" in files:
            loops.append(json.load(open(os.path.join(root, "summary.json")))["wall_time_s"])
run_med = statistics.median(rows)
loop_med = statistics.median(loops)
print(f"per run (1 worker): median {run_med:.3f} s; simulation loop of the same scenario: median {loop_med:.3f} s"
      f" (rerun, {len(loops)} runs); overhead beyond the loop {100 * (run_med / loop_med - 1):.1f} %")
d = os.path.join(out, f"{tag}-c2-{rounds}")
for name in ("results.csv", "results.parquet"):
    print(f"{name}: {os.path.getsize(os.path.join(d, name))} bytes for {n} rows")
PY
done
