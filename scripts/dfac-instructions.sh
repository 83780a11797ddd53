#!/usr/bin/env bash
# Instructions per DFAC frame, deterministic (callgrind counts instructions, not time): the
# difference between replaying 2000 and 1000 recorded frames, divided by 1000, so fixed costs
# cancel. Usage: scripts/dfac-instructions.sh
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { apt-get update -qq && apt-get install -y -qq valgrind; }
cargo build --release -q --example dfac_frames
count() {
  valgrind --tool=callgrind --callgrind-out-file=/tmp/dfac-callgrind.$1${2:-} --toggle-collect='*replay*' \
    target/release/examples/dfac_frames "$1" ${2:-} >/dev/null 2>/tmp/dfac-callgrind.log.$1${2:-}
  grep -E '^summary:|^totals:' /tmp/dfac-callgrind.$1${2:-} | head -1 | awk '{print $2}'
}
# The task set on its lockstep executive, then the same tasks called by hand.
for mode in "" hand; do
  a=$(count 1000 $mode)
  b=$(count 2000 $mode)
  echo "instructions (${mode:-executive}): 1000 frames $a, 2000 frames $b, per frame $(( (b - a) / 1000 ))"
done
