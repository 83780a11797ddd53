#!/usr/bin/env bash
# same-outputs.sh OLD_REV [NEW_REV=HEAD]: prove a refactor kept every command's outputs
# byte-identical. Builds `dfac` (release) at both revisions, runs with each:
#   closed  dfac run        (the default scenario, 24 h simulated: 5 s to 1 min here, by load;
#           with SAME_DURATION_S set, --duration $SAME_DURATION_S)
#   open    dfac run --open-loop --duration $SAME_DURATION_S (default 86400 s)
#   pil     dfac pil --duration $SAME_PIL_DURATION_S         (default 3600 s, lockstep)
#   replay  dfac replay sensors.log                          (the PIL run's controller log)
# and compares old against new: exit codes, command and telemetry hashes, report.md and the
# terminal output (host-timing values masked, see mask_text), summary.json and controller.json
# (timing fields removed), every other file by sha256 (timing.json excepted: host timing by
# nature). Prints a table; exit 0 only when everything is the same (1 when not, 2 on misuse).
# Env: SAME_OLD_TARGET / SAME_NEW_TARGET (cargo target dirs, default target/same-old and
# target/same-new), SAME_DURATION_S, SAME_PIL_DURATION_S, SAME_SELFCHECK=1 (first run NEW twice
# on the open-loop and PIL cases and require the masked outputs to match: tests the mask),
# SAME_KEEP=1 (keep the temporary folder), SAME_COMPARE_ONLY=DIR (no build, no run: compare
# the outputs a SAME_KEEP=1 run left in DIR again, e.g. after a mask change).
set -euo pipefail

if [[ $# -lt 1 || $# -gt 2 ]]; then
  echo "usage: $0 OLD_REV [NEW_REV]" >&2
  exit 2
fi
repo=$(git -C "$(dirname "$0")" rev-parse --show-toplevel)
cd "$repo"
old_rev=$(git rev-parse --verify "$1^{commit}")
new_rev=$(git rev-parse --verify "${2:-HEAD}^{commit}")
old_tgt=$(realpath -m "${SAME_OLD_TARGET:-target/same-old}")
new_tgt=$(realpath -m "${SAME_NEW_TARGET:-target/same-new}")
dur=${SAME_DURATION_S:-86400}
closed_dur=()
[[ -n ${SAME_DURATION_S:-} ]] && closed_dur=(--duration "$SAME_DURATION_S")
pil_dur=${SAME_PIL_DURATION_S:-3600}

if [[ -n ${SAME_COMPARE_ONLY:-} ]]; then
  work=$SAME_COMPARE_ONLY
else
  work=$(mktemp -d "${TMPDIR:-/tmp}/same-outputs.XXXXXX")
fi
cleanup() {
  [[ -n ${SAME_COMPARE_ONLY:-} ]] && return
  for w in "$work"/src-*; do
    [[ -d $w ]] && git worktree remove --force "$w" 2>/dev/null || true
  done
  git worktree prune 2>/dev/null || true
  if [[ ${SAME_KEEP:-0} == 1 ]]; then echo "kept $work" >&2; else rm -rf "$work"; fi
}
trap cleanup EXIT

# build TAG REV TARGET: the binary at $work/bin-TAG/dfac.
build() {
  local tag=$1 rev=$2 tgt=$3 src=$work/src-$1
  git worktree add --quiet --detach "$src" "$rev"
  echo "== building $tag (${rev:0:12}) into $tgt" >&2
  if ! (cd "$src" && CARGO_TARGET_DIR=$tgt cargo build --release --bin dfac) >"$work/build-$tag.log" 2>&1; then
    tail -n 30 "$work/build-$tag.log" >&2
    echo "build of $tag failed" >&2
    exit 2
  fi
  mkdir -p "$work/bin-$tag"
  cp "$tgt/release/dfac" "$work/bin-$tag/dfac"
}

# run_cases BIN DIR CASES...: each case into DIR/CASE (relative paths, cwd DIR, so no
# absolute folder reaches the outputs), its stdout, stderr and exit code beside it.
run_cases() {
  local bin=$1 dir=$2 c rc
  shift 2
  mkdir -p "$dir"
  for c in "$@"; do
    echo "== $(date -u +%T) $dir: $c" >&2
    set +e
    case $c in
      closed) (cd "$dir" && "$bin" run --quiet "${closed_dur[@]}" --out closed) ;;
      open) (cd "$dir" && "$bin" run --quiet --open-loop --duration "$dur" --out open) ;;
      pil) (cd "$dir" && "$bin" pil --quiet --duration "$pil_dur" --out pil) ;;
      replay) (cd "$dir/pil" && "$bin" replay sensors.log) ;;
    esac >"$dir/$c.stdout" 2>"$dir/$c.stderr"
    rc=$?
    set -e
    echo "$rc" >"$dir/$c.rc"
  done
}

# The mask: values that depend on the host's clock or load, not on the simulation. awk tags
# each line: 'T|' in a host-timing section of report.md (from '## Timing (', '### Timing (' or
# "### The DFAC's task set" to the next '## ' heading), 'P|' in its pWCET table, '-|'
# elsewhere; the budget basis of the RTA and schedulability (budgets, not measurements) stays
# '-|'. The sed rules then mask values, not lines:
#  1-2 the simulation loop's wall time and real-time factor (report.md's first line, the
#      terminal's 'dfac (...)' line);
#  3   every decimal in a timing line: host times in us and statistics over them (latency,
#      execution, response, utilisation, frame demand);
#  4-6 the verdicts drawn from those: RTA schedulable or not, U below/above Liu-Layland, frame
#      demand fits or exceeds, each task's 'meets';
#  7   frame counters decided by host execution time against budgets or the frame;
#  8   each task's 'over budget' count (the last cell of its execution-time row);
#  9   the pWCET row after task and samples: the MBPTA tests, the fit or its absence, the
#      verdict (which test failed) all follow the measured times.
mask_text() {
  awk '/^## /{t=0} /^##+ Timing \(|^### The DFAC.s task set/{t=1}
       t && /^### /{t=1} t && /^### Per task: pWCET/{t=2} t && /^### RTA .*\(budget\)/{t=3}
       t && /^Basis `measured/{t=1} t && /^Basis `budget`/{t=3}
       {print (t == 1 ? "T|" : t == 2 ? "P|" : "-|") $0}' "$1" |
    sed -E \
      -e 's/in [0-9.]+ s wall \(x[0-9]+ real time\)/in <wall> s wall (x<n> real time)/' \
      -e 's/in [0-9.]+ s wall, x[0-9]+ real time/in <wall> s wall, x<n> real time/' \
      -e '/^T\|/s/([ (|])[0-9]+\.[0-9]+(e[-+]?[0-9]+)?/\1<t>/g' \
      -e '/^T\|/s/(NOT )?schedulable/<sched>/' \
      -e '/^T\|/s/U (below|above) it/U <cmp> it/; /^T\|/s/(fits in|exceeds) the base/<fit> the base/' \
      -e '/^T\|/s/\| (yes|NO) \|$/| <meets> |/' \
      -e '/^T\|/s/(overruns|skipped|late|budget violations) [0-9]+/\1 <n>/g' \
      -e '/^T\|\| [a-z0-9_]+ \|.*\| [0-9]+ \|$/s/\| [0-9]+ \|$/| <n> |/' \
      -e 's/^(P\|\| [a-z0-9_]+ \| [0-9]+ \|).*\|$/\1 <mbpta> |/' |
    cut -c3-
}

# A command's stdout, masked. The PIL children share it: the controller's line and the plant's
# summary may come in either order, so the controller's line is put first.
stdout_of() {
  if [[ $2 == pil ]]; then
    mask_text "$1" | { grep '^dfac controller:' || true; }
    mask_text "$1" | { grep -v '^dfac controller:' || true; }
  else
    mask_text "$1"
  fi
}

# Timing fields removed before a JSON comparison.
json_strip() {
  python3 - "$1" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
# summary.json: wall time of the loop and the real-time factor; controller.json: the
# executive's timing evidence.
for k in ("wall_time_s", "real_time_factor", "timing", "dfac_tasks"):
    d.pop(k, None)
print(json.dumps(d, indent=1, sort_keys=True))
PY
}

# Files that are host timing by nature (not compared).
timing_files='^(timing\.json)$'

rows=()
diffs=0
excerpts=$work/excerpts
: >"$excerpts"
row() { rows+=("$1|$2|$3|$4|$5"); }
short() { sha256sum "$1" | cut -c1-12; }

# same CASE ITEM FILE_A FILE_B: compare two (prepared) files, record the row, excerpt a diff.
same() {
  local case=$1 item=$2 a=$3 b=$4 ha hb
  ha=$( [[ -e $a ]] && short "$a" || echo missing)
  hb=$( [[ -e $b ]] && short "$b" || echo missing)
  if [[ $ha != missing && $ha == "$hb" ]]; then
    row "$case" "$item" "$ha" "$hb" same
  else
    row "$case" "$item" "$ha" "$hb" DIFFERENT
    diffs=$((diffs + 1))
    { echo "--- $case $item"; diff -u "$a" "$b" 2>&1 | head -n 40 || true; } >>"$excerpts"
  fi
}

# value CASE ITEM A B: compare two values (the table shows their first 12 characters).
value() {
  if [[ $3 == "$4" ]]; then
    row "$1" "$2" "${3:0:12}" "${4:0:12}" same
  else
    row "$1" "$2" "${3:0:12}" "${4:0:12}" DIFFERENT
    diffs=$((diffs + 1))
    echo "--- $1 $2: '$3' vs '$4'" >>"$excerpts"
  fi
}

hash_of() {
  [[ -f $1 ]] && python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])' "$1" "$2" || echo missing
}

# compare DIR_A DIR_B CASES...: old (A) against new (B).
compare() {
  local A=$1 B=$2 c f m=$work/masked
  shift 2
  mkdir -p "$m"
  for c in "$@"; do
    value "$c" "exit code" "$(cat "$A/$c.rc")" "$(cat "$B/$c.rc")"
    stdout_of "$A/$c.stdout" "$c" >"$m/a"
    stdout_of "$B/$c.stdout" "$c" >"$m/b"
    same "$c" "stdout (masked)" "$m/a" "$m/b"
    [[ $c == replay ]] && continue
    value "$c" "command_hash" "$(hash_of "$A/$c/summary.json" command_hash)" "$(hash_of "$B/$c/summary.json" command_hash)"
    value "$c" "telemetry_hash" "$(hash_of "$A/$c/summary.json" telemetry_hash)" "$(hash_of "$B/$c/summary.json" telemetry_hash)"
    # Every file of either folder.
    while IFS= read -r f; do
      if [[ $f =~ $timing_files ]]; then
        row "$c" "$f" "-" "-" "skipped (timing)"
      elif [[ ! -f $A/$c/$f || ! -f $B/$c/$f ]]; then
        same "$c" "$f" "$A/$c/$f" "$B/$c/$f"
      elif [[ $f == report.md ]]; then
        mask_text "$A/$c/$f" >"$m/a"
        mask_text "$B/$c/$f" >"$m/b"
        same "$c" "$f (masked)" "$m/a" "$m/b"
      elif [[ $f == summary.json || $f == controller.json ]]; then
        json_strip "$A/$c/$f" >"$m/a"
        json_strip "$B/$c/$f" >"$m/b"
        same "$c" "$f (timing removed)" "$m/a" "$m/b"
      else
        same "$c" "$f" "$A/$c/$f" "$B/$c/$f"
      fi
    done < <( (cd "$A/$c" && find . -type f; cd "$B/$c" && find . -type f) 2>/dev/null | sed 's|^\./||' | sort -u)
  done
}

table() {
  printf '%-7s %-34s %-13s %-13s %s\n' case item old new verdict
  local r
  for r in "${rows[@]}"; do
    IFS='|' read -r a b c d e <<<"$r"
    printf '%-7s %-34s %-13s %-13s %s\n' "$a" "$b" "$c" "$d" "$e"
  done
}

start=$SECONDS
fresh=1
[[ -n ${SAME_COMPARE_ONLY:-} ]] && fresh=0
if ((fresh)); then
  build old "$old_rev" "$old_tgt"
  build new "$new_rev" "$new_tgt"
fi

if [[ ${SAME_SELFCHECK:-0} == 1 ]]; then
  echo "== self-check: NEW twice on open, pil, replay" >&2
  if ((fresh)); then
    run_cases "$work/bin-new/dfac" "$work/self-1" open pil replay
    run_cases "$work/bin-new/dfac" "$work/self-2" open pil replay
  fi
  compare "$work/self-1" "$work/self-2" open pil replay
  echo "self-check (NEW against NEW):"
  table
  if ((diffs > 0)); then
    cat "$excerpts"
    echo "self-check FAILED: the mask lets host timing through; fix the mask first" >&2
    exit 1
  fi
  rows=()
fi

cases=(closed open pil replay)
if ((fresh)); then
  run_cases "$work/bin-old/dfac" "$work/old" "${cases[@]}"
  run_cases "$work/bin-new/dfac" "$work/new" "${cases[@]}"
fi
compare "$work/old" "$work/new" "${cases[@]}"

echo "old ${old_rev:0:12}  new ${new_rev:0:12}  duration ${dur} s, PIL ${pil_dur} s; $((SECONDS - start)) s"
table
if ((diffs > 0)); then
  echo
  echo "$diffs DIFFERENT; excerpts:"
  cat "$excerpts"
  exit 1
fi
echo "all the same"
