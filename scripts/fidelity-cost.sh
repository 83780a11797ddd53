#!/usr/bin/env bash
# The fine model's frame cost against its fidelity: gravity degree x order 2, 10 (the default),
# 20, 40, 70, and the box aerodynamics against the panels (at degree 10), so a user can choose a
# fidelity by its price. Two measures of the same builds:
#  - instructions per plant frame: callgrind, inclusive in `Plant::step` only (start-up, the
#    DFAC and the report not counted), over a 120 s run (1200 frames), divided by 1200;
#    deterministic, the machine's load does not move it;
#  - the simulation loop's wall time of a 6 h closed-loop run (fine model, DFAC, executive;
#    `summary.json` wall_time_s), ROUNDS interleaved rounds (default 3), the median.
# Usage: scripts/fidelity-cost.sh [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind; }
cargo build --release -q
bin=$PWD/target/release/dfac
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
configs=(g2 g10 g20 g40 g70 box)
for d in 2 10 20 40 70; do
  printf '[plant.gravity]\ndegree = %d\norder = %d\n' "$d" "$d" >"$tmp/g$d.toml"
done
args() { # the scenario arguments of a configuration
  case $1 in
    box) echo "--aero box" ;;
    *) echo "--scenario $tmp/$1.toml" ;;
  esac
}
declare -A instr wall
for c in "${configs[@]}"; do
  # shellcheck disable=SC2046
  valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.$c" \
    --toggle-collect='dfac_sim::plant::Plant::step' \
    "$bin" run --quiet --duration 120 --telemetry-every 0 $(args "$c") --out "$tmp/cg-$c" \
    >/dev/null 2>"$tmp/cg-$c.log" || true # exit 1: 120 s do not meet TABLE 1
  n=$(awk '/^summary:/ {print $2}' "$tmp/cg.$c")
  [ -n "$n" ] && [ "$n" -gt 0 ] || { echo "no instructions counted for $c" >&2; exit 1; }
  instr[$c]=$((n / 1200))
done
for r in $(seq "$rounds"); do
  for c in "${configs[@]}"; do
    # shellcheck disable=SC2046
    "$bin" run --quiet --duration 21600 --telemetry-every 0 $(args "$c") --out "$tmp/w-$c-$r" \
      >/dev/null 2>&1 || true
    wall[$c]+="$(python3 -c "import json; print(json.load(open('$tmp/w-$c-$r/summary.json'))['wall_time_s'])") "
  done
done
med() { python3 -c "import statistics,sys; print(statistics.median(float(x) for x in sys.argv[1:]))" $1; }
base_i=${instr[g10]}
base_w=$(med "${wall[g10]}")
printf '| configuration | instructions / plant frame | vs default | 6 h loop wall, median of %d | vs default |\n|---|---|---|---|---|\n' "$rounds"
for c in "${configs[@]}"; do
  w=$(med "${wall[$c]}")
  case $c in box) name="box aerodynamics, degree 10" ;; *) name="gravity degree x order ${c#g}, panels" ;; esac
  python3 -c "print(f'| $name | {${instr[$c]}:,} | {${instr[$c]}/$base_i:.2f} | {$w:.2f} s | {$w/$base_w:.2f} |')"
done
