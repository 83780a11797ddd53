#!/usr/bin/env bash
# The fine model's speed levers (issue 22) against an older build, side by side:
#  1. instructions per plant frame (callgrind, inclusive in `Plant::step`, 120 s run / 1200
#     frames; deterministic) of OLD_REV's default, of this tree with every lever off (the
#     old settings) and with each keyed lever alone, and of this tree's default;
#  2. the plant alone in CPU time: `sim/examples/frames.rs` (the default plant open loop) of
#     both builds, alternating, ROUNDS rounds (default 5), 20,000 and 220,000 frames: the
#     difference over 200,000 frames is the frame (start-up cancels); medians and the ratio;
#  3. the 24 h default run, OLD_REV's build and this tree's alternating, ROUNDS rounds: the
#     simulation loop (summary.json wall_time_s) and the whole command, medians and the
#     new / old ratio of the medians.
# Usage: scripts/speed-levers.sh OLD_REV [ROUNDS]
# Env: SPEED_OLD_TARGET (cargo target dir for OLD_REV, default target/speed-old); with
# SPEED_OLD_BUILT=1 its release/dfac and release/examples/frames are taken as OLD_REV's build
# as they are (a target dir built earlier from another checkout of OLD_REV), not rebuilt.
set -euo pipefail
[[ $# -ge 1 ]] || { echo "usage: $0 OLD_REV [ROUNDS]" >&2; exit 2; }
repo=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
cd "$repo"
old_rev=$(git rev-parse --verify "$1^{commit}")
rounds=${2:-5}
old_tgt=$(realpath -m "${SPEED_OLD_TARGET:-target/speed-old}")
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind; }
tmp=$(mktemp -d)
cleanup() {
  git worktree remove --force "$tmp/old-src" 2>/dev/null || true
  git worktree prune 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
if [[ -z ${SPEED_OLD_BUILT:-} ]]; then
  git worktree add --quiet --detach "$tmp/old-src" "$old_rev"
  echo "== building ${old_rev:0:12} into $old_tgt and this tree" >&2
  (cd "$tmp/old-src" && CARGO_TARGET_DIR=$old_tgt cargo build --release -q --bin dfac &&
    CARGO_TARGET_DIR=$old_tgt cargo build --release -q -p dfac-sim --example frames)
fi
cargo build --release -q --bin dfac
cargo build --release -q -p dfac-sim --example frames
old=$old_tgt/release/dfac
new=$PWD/target/release/dfac
old_frames=$old_tgt/release/examples/frames
new_frames=$PWD/target/release/examples/frames

# Overlays on the default scenario. "off": the settings of the code before the levers.
off='[plant.gravity]
stages = "every"
boundary_every = 1
[plant.atmosphere]
update_interval_s = 1.0
[plant.wind]
update_interval_s = 1.0
[plant.magnetic]
update_interval_s = 1.0
[plant.integrator]
cache_order = 1'
printf '%s\n' "$off" >"$tmp/off.toml"
printf '%s\n' "$off" | sed 's/stages = "every"/stages = "reuse"/' >"$tmp/reuse.toml"
printf '%s\n' "$off" | sed 's/stages = "every"/stages = "predicted"/' >"$tmp/predicted.toml"
printf '%s\n' "$off" | sed 's/stages = "every"/stages = "predicted"/; s/boundary_every = 1/boundary_every = 2/' \
  >"$tmp/boundary.toml"
printf '[plant.gravity]\nstages = "every"\n' >"$tmp/caches.toml"
configs=(old off reuse predicted boundary caches default)
declare -A name=(
  [old]="${old_rev:0:7} (before the levers), default"
  [off]="this tree, every lever off (gravity every stage; caches 1 s, linear)"
  [reuse]="this tree, gravity reuse only"
  [predicted]="this tree, gravity predicted only (stage 4 every step)"
  [boundary]="this tree, gravity predicted, stage 4 every 2nd step, only"
  [caches]="this tree, environment caches only (5 s / 5 s / 2 s, quadratic)"
  [default]="this tree, default (gravity predicted with stage 4 every 2nd step, caches quadratic)"
)
declare -A instr
for c in "${configs[@]}"; do
  bin=$new
  args=()
  case $c in
    old) bin=$old ;;
    default) ;;
    *) args=(--scenario "$tmp/$c.toml") ;;
  esac
  valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.$c" \
    --toggle-collect='dfac_sim::plant::Plant::step' \
    "$bin" run --quiet --duration 120 --telemetry-every 0 "${args[@]}" --out "$tmp/cg-$c" \
    >/dev/null 2>"$tmp/cg-$c.log" || true # exit 1: 120 s do not meet TABLE 1
  n=$(awk '/^summary:/ {print $2}' "$tmp/cg.$c")
  [[ -n $n && $n -gt 0 ]] || { echo "no instructions counted for $c" >&2; exit 1; }
  instr[$c]=$((n / 1200))
done
printf '| build and setting | instructions / plant frame | vs %s |\n|---|---|---|\n' "${old_rev:0:7}"
for c in "${configs[@]}"; do
  python3 -c "print(f'| ${name[$c]} | {${instr[$c]}:,} | {${instr[$c]}/${instr[old]}:.3f} |')"
done

declare -A per_frame
# CPU seconds (user + system) of one command: steadier than its wall time on a shared host.
secs() { local TIMEFORMAT='%3U %3S' t; t=$( { time "$@" >/dev/null; } 2>&1 ); python3 -c "print(sum(map(float, '$t'.split())))"; }
for r in $(seq "$rounds"); do
  for v in old new; do
    f=$old_frames; [[ $v == new ]] && f=$new_frames
    a=$(secs "$f" 20000)
    b=$(secs "$f" 220000)
    per_frame[$v]+="$(python3 -c "print(($b - $a) / 200000 * 1e6)") "
  done
done
python3 - "${per_frame[old]}" "${per_frame[new]}" "$rounds" "${old_rev:0:7}" <<'PY'
import statistics as st, sys
o, n = ([float(x) for x in a.split()] for a in sys.argv[1:3])
print(f"\nThe plant alone (sim/examples/frames.rs), {sys.argv[3]} alternating rounds, us per frame: "
      f"old {[round(x, 3) for x in o]}, new {[round(x, 3) for x in n]}\n")
print(f"| measure | {sys.argv[4]} | this tree | new / old |\n|---|---|---|---|")
print(f"| plant frame, CPU time | {st.median(o):.3f} us | {st.median(n):.3f} us | {st.median(n) / st.median(o):.3f} |")
PY

declare -A loop proc
for r in $(seq "$rounds"); do
  for v in old new; do
    bin=$old; [[ $v == new ]] && bin=$new
    t0=$(date +%s.%N)
    "$bin" run --quiet --telemetry-every 0 --out "$tmp/w-$v-$r" >/dev/null 2>&1 || true
    t1=$(date +%s.%N)
    proc[$v]+="$(python3 -c "print($t1 - $t0)") "
    loop[$v]+="$(python3 -c "import json; print(json.load(open('$tmp/w-$v-$r/summary.json'))['wall_time_s'])") "
  done
done
python3 - "${loop[old]}" "${loop[new]}" "${proc[old]}" "${proc[new]}" "$rounds" "${old_rev:0:7}" <<'PY'
import statistics as st, sys
lo, ln, po, pn = ([float(x) for x in a.split()] for a in sys.argv[1:5])
rounds, rev = sys.argv[5], sys.argv[6]
print(f"\n24 h default run, {rounds} alternating rounds, medians (every round: old loop {lo}, new loop {ln})\n")
print(f"| measure | {rev} | this tree | new / old |\n|---|---|---|---|")
for what, o, n in (("simulation loop", lo, ln), ("whole command", po, pn)):
    mo, mn = st.median(o), st.median(n)
    print(f"| {what} | {mo:.2f} s | {mn:.2f} s | {mn / mo:.3f} |")
PY
