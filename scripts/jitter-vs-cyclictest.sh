#!/usr/bin/env bash
# Release latency of the dfac executive against cyclictest, same period and priority, alternating
# in one invocation: cyclictest, dfac timing, cyclictest, dfac timing, ...
#
#   scripts/jitter-vs-cyclictest.sh [PERIOD_MS=1] [PRIORITY=80] [LOOPS=10000] [ROUNDS=2]
#
# Environment:
#   RESOLUTION=ns|us   ns (default): cyclictest -N, histogram in ns buckets, so both tools are
#                      compared at ns resolution; us: cyclictest's default 1 us buckets (values
#                      truncated), and dfac's latencies are truncated the same way.
#   HIST_MAX_US=N      cyclictest histogram bound in us (default 1000); larger latencies are
#                      counted as overflows (the max is still exact).
#   OUT=DIR            where the raw outputs go (default runs/jitter-<UTC time>).
#   CARGO_TARGET_DIR   honoured for the build.
#
# Both tools measure the same thing: after clock_nanosleep(TIMER_ABSTIME) returns, now -
# scheduled release. Both run one thread at SCHED_FIFO PRIORITY with mlockall and
# /dev/cpu_dma_latency held at 0 (cyclictest's default; dfac timing's default), no affinity.
# Quantiles are nearest-rank over all samples of all rounds of each tool (and per round).
set -euo pipefail

period_ms=${1:-1}
prio=${2:-80}
loops=${3:-10000}
rounds=${4:-2}
resolution=${RESOLUTION:-ns}
hist_max_us=${HIST_MAX_US:-1000}

cd "$(dirname "$0")/.."
root=$PWD

if [[ $resolution != ns && $resolution != us ]]; then
    echo "RESOLUTION must be ns or us, got '$resolution'" >&2
    exit 2
fi
if (( rounds < 1 )); then
    echo "ROUNDS must be >= 1" >&2
    exit 2
fi
period_us=$(awk -v p="$period_ms" 'BEGIN { printf "%d", p * 1000 + 0.5 }')
if (( period_us < 1 )); then
    echo "period $period_ms ms is below 1 us" >&2
    exit 2
fi

as_root() {
    if [[ $(id -u) -eq 0 ]]; then "$@"; else sudo -n "$@"; fi
}

if ! command -v cyclictest >/dev/null 2>&1; then
    echo "== cyclictest not found: installing rt-tests"
    as_root env DEBIAN_FRONTEND=noninteractive apt-get update -q
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q rt-tests
fi

echo "== building dfac (release)"
cargo build --release --quiet --bin dfac
dfac="${CARGO_TARGET_DIR:-$root/target}/release/dfac"
[[ -x $dfac ]] || { echo "no binary at $dfac" >&2; exit 3; }

out=${OUT:-$root/runs/jitter-$(date -u +%Y%m%dT%H%M%S)}
mkdir -p "$out"

echo "== machine: $(nproc) CPU(s), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//'), kernel $(uname -r)"
echo "== period ${period_ms} ms (${period_us} us), SCHED_FIFO ${prio}, ${loops} loops x ${rounds} rounds, resolution ${resolution}; raw output in $out"

if [[ $resolution == ns ]]; then
    ct_res=(-N -h $(( hist_max_us * 1000 )))
else
    ct_res=(-h "$hist_max_us")
fi

# A cyclictest histogram (bucket count lines) -> one value per sample, in ns; overflowed
# samples are counted at the histogram bound (so counts and lower quantiles stay right).
ct_samples() {
    awk -v scale="$([[ $resolution == ns ]] && echo 1 || echo 1000)" -v bound="$(( hist_max_us * 1000 ))" '
        /^[0-9]+[ \t]+[0-9]+/ { n = $2 + 0; v = ($1 + 0) * scale; for (i = 0; i < n; i++) print v }
        /Histogram Overflows:/ { n = $NF + 0; for (i = 0; i < n; i++) print bound }
    ' "$1"
}
ct_overflows() { awk '/Histogram Overflows:/ { print $NF + 0 }' "$1"; }
ct_max_ns() {
    awk -v scale="$([[ $resolution == ns ]] && echo 1 || echo 1000)" \
        '/Max Latencies:/ { print ($NF + 0) * scale }' "$1"
}
# dfac's per-frame latencies (ns), truncated to whole us when comparing at us resolution.
dfac_samples() {
    awk -v us="$([[ $resolution == us ]] && echo 1 || echo 0)" \
        'NR > 1 { v = $1 + 0; if (us) v = int(v / 1000) * 1000; print v }' "$1/release_latency_frames.csv"
}
# stdin: samples (ns), one per line; prints "count median p99 max" (nearest rank), max
# optionally overridden by $1 (cyclictest's exact max when its histogram overflowed).
stats() {
    sort -n | awk -v maxover="${1:-}" '
        { v[NR] = $1 }
        END {
            if (NR == 0) { print "0 nan nan nan"; exit }
            m = int(0.5 * NR); if (m < 0.5 * NR) m++; if (m < 1) m = 1
            p = int(0.99 * NR); if (p < 0.99 * NR) p++; if (p < 1) p = 1
            mx = v[NR]; if (maxover != "" && maxover + 0 > mx) mx = maxover + 0
            printf "%d %d %d %d\n", NR, v[m], v[p], mx
        }'
}
fmt_us() { awk -v n="$1" 'BEGIN { printf "%.2f", n / 1000 }'; }

: > "$out/ct-all.ns"
: > "$out/dfac-all.ns"
ct_over_total=0
ct_max_total=0
declare -a rows
for r in $(seq 1 "$rounds"); do
    echo "== round $r/$rounds: cyclictest"
    cyclictest -m -p "$prio" -i "$period_us" -l "$loops" -q "${ct_res[@]}" > "$out/ct-$r.txt"
    ct_samples "$out/ct-$r.txt" > "$out/ct-$r.ns"
    over=$(ct_overflows "$out/ct-$r.txt")
    cmax=$(ct_max_ns "$out/ct-$r.txt")
    ct_over_total=$(( ct_over_total + over ))
    (( cmax > ct_max_total )) && ct_max_total=$cmax
    cat "$out/ct-$r.ns" >> "$out/ct-all.ns"
    read -r cn cmed cp99 cmx < <(stats "$cmax" < "$out/ct-$r.ns")

    echo "== round $r/$rounds: dfac timing"
    "$dfac" timing --tasks dfac --period-ms "$period_ms" --priority "$prio" --frames "$loops" \
        --mlock --quiet --out "$out/dfac-$r" > /dev/null
    dfac_samples "$out/dfac-$r" > "$out/dfac-$r.ns"
    cat "$out/dfac-$r.ns" >> "$out/dfac-all.ns"
    read -r dn dmed dp99 dmx < <(stats < "$out/dfac-$r.ns")
    missed=$(awk -F: '/"overruns"|"skipped"|"late"/ { gsub(/[ ,]/, "", $2); s += $2 } END { print s + 0 }' \
        "$out/dfac-$r/timing.json")
    rows+=("$(printf '| %d | %d | %s | %s | %s | %d | %d | %s | %s | %s | %d |' \
        "$r" "$cn" "$(fmt_us "$cmed")" "$(fmt_us "$cp99")" "$(fmt_us "$cmx")" "$over" \
        "$dn" "$(fmt_us "$dmed")" "$(fmt_us "$dp99")" "$(fmt_us "$dmx")" "$missed")")
done

read -r cn cmed cp99 cmx < <(stats "$ct_max_total" < "$out/ct-all.ns")
read -r dn dmed dp99 dmx < <(stats < "$out/dfac-all.ns")
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b > 0) printf "%.3f", a / b; else print "inf" }'; }
verdict() { awk -v r="$1" -v t="$2" 'BEGIN { print (r + 0 <= t + 0) ? "within" : "NOT within" }'; }
rmed=$(ratio "$dmed" "$cmed")
rp99=$(ratio "$dp99" "$cp99")

echo
echo "Release latency (us), period ${period_ms} ms, SCHED_FIFO ${prio}, ${resolution} resolution"
echo
echo "| round | cyclictest n | median | p99 | max | hist. overflows | dfac n | median | p99 | max | overruns+skipped+late |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for row in "${rows[@]}"; do echo "$row"; done
printf '| all | %d | %s | %s | %s | %d | %d | %s | %s | %s | |\n' \
    "$cn" "$(fmt_us "$cmed")" "$(fmt_us "$cp99")" "$(fmt_us "$cmx")" "$ct_over_total" \
    "$dn" "$(fmt_us "$dmed")" "$(fmt_us "$dp99")" "$(fmt_us "$dmx")"
echo
echo "dfac / cyclictest: median ${rmed} ($(verdict "$rmed" 1.1) 1.1x), p99 ${rp99} ($(verdict "$rp99" 1.25) 1.25x)"
if (( ct_over_total * 100 > cn )); then
    echo "warning: more than 1 % of cyclictest samples overflowed its histogram (HIST_MAX_US=$hist_max_us): its p99 is a lower bound"
fi
echo "raw output: $out"
