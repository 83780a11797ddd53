#!/usr/bin/env bash
# End-to-end wall time of `dfac run` on the default scenario (24 h simulated), closed loop and
# open loop alternately, 3 rounds, without telemetry.csv, with the default one (every 10th
# frame) and with every frame; prints each run's loop wall
# time (summary.json), the process time, and the medians. Usage: scripts/run-times.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
out=$(mktemp -d)
declare -A loop proc
for round in 1 2 3; do
  for mode in closed open closed-default closed-csv; do
    args=(run --quiet --out "$out/$mode-$round")
    case $mode in
      open) args+=(--open-loop --telemetry-every 0) ;;
      closed) args+=(--telemetry-every 0) ;;
      closed-default) ;;
      closed-csv) args+=(--telemetry-every 1) ;;
    esac
    t0=$(date +%s.%N)
    target/release/dfac "${args[@]}" >/dev/null 2>&1 || true   # exit 1 = TABLE 1 not met
    t1=$(date +%s.%N)
    w=$(python3 -c "import json,sys; print(json.load(open('$out/$mode-$round/summary.json'))['wall_time_s'])")
    loop[$mode]+="$w "
    proc[$mode]+="$(python3 -c "print($t1-$t0)") "
  done
done
med() { python3 -c "import statistics,sys; v=[float(x) for x in sys.argv[1:]]; print(f'{statistics.median(v):.3f}')" $1; }
printf "%-12s %-28s %-28s %s\n" mode "loop wall s (3 runs)" "process s (3 runs)" "median loop / process; real-time factor"
sim=$(python3 -c "import json; print(json.load(open('$out/closed-1/summary.json'))['sim_time_s'])")
for mode in closed open closed-default closed-csv; do
  ml=$(med "${loop[$mode]}"); mp=$(med "${proc[$mode]}")
  printf "%-12s %-28s %-28s %s / %s; x%.0f\n" "$mode" "${loop[$mode]}" "${proc[$mode]}" "$ml" "$mp" "$(python3 -c "print($sim/$ml)")"
done
rm -rf "$out"
