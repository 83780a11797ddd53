#!/usr/bin/env bash
# Wall-clock PIL: plant and controller processes, each on its own executive on
# CLOCK_MONOTONIC at 100 ms, SCHED_FIFO 80, memory locked, pinned to CPUs 0 and 1, for
# DURATION simulated (= wall) seconds. Prints the link counters (missed frames) of both
# sides, the latency distributions, both executives' release latency, and the hypervisor
# steal time during the run (/proc/stat), which no priority can prevent. With MONITOR=1 a
# `dfac monitor` is attached for the whole run (one line per simulated minute) and its count
# of frames received and lost is printed (its output in OUT.monitor.txt).
# Usage: [MONITOR=1] scripts/pil-wall-clock.sh [DURATION_S=600] [OUT=runs/pil-wall-clock-<UTC>]
set -euo pipefail
cd "$(dirname "$0")/.."
dur=${1:-600}
out=${2:-runs/pil-wall-clock-$(date -u +%Y%m%dT%H%M%S)}
cargo build --release -q
steal() { awk '/^cpu /{print $9}' /proc/stat; }
run_id=wallclock-$$
# dfac pil refuses a non-empty results folder: the monitor's output goes beside it.
mkdir -p "$(dirname "$out")"
s0=$(steal)
if [ "${MONITOR:-0}" = 1 ]; then
  target/release/dfac monitor --run-id "$run_id" --every 600 >"$out.monitor.txt" 2>&1 &
fi
target/release/dfac pil --wall-clock --duration "$dur" --fifo 80 --mlock --run-id "$run_id" \
  --plant-cpu 0 --controller-cpu 1 --quiet --out "$out" >/dev/null 2>&1 || true
s1=$(steal)
wait
if [ "${MONITOR:-0}" = 1 ]; then tail -n 1 "$out.monitor.txt"; fi
python3 - "$out" "$s0" "$s1" "$(getconf CLK_TCK)" <<'PY'
import json, sys
out, s0, s1, hz = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
s = json.load(open(f"{out}/summary.json"))
c = json.load(open(f"{out}/controller.json"))
l = s["pil_link"]
ms = lambda d, k: d[k] / 1e6
def counters(name, x):
    print(f"{name}: fresh {x['fresh']}, stale {x['stale']}, ahead {x['ahead']}, missing {x['missing']}, "
          f"repeated {x['repeated']}, gap frames {x['gap_frames']}")
counters("commands at the plant", l["commands"])
counters("sensor frames at the controller", c["link"]["sensors"])
print(f"safe-mode frames {c['link']['safe']}, predicted {c['link']['predicted']}, log records dropped {c['link']['records_dropped']}")
for name, d in [("end to end (sample -> command applied)", l["end_to_end"]),
                ("sample -> command published", l["sample_to_command"]),
                ("sample -> sensor frame published", l["sample_to_publish"])]:
    print(f"{name}: n {d['count']}, min {ms(d,'min_ns'):.3f} ms, p50 {ms(d,'p50_ns'):.3f}, p99 {ms(d,'p99_ns'):.3f}, "
          f"p99.99 {ms(d,'p9999_ns'):.3f}, max {ms(d,'max_ns'):.3f}")
t = json.load(open(f"{out}/timing.json"))
for who, tr in [("plant", t), ("controller", c["timing"])]:
    r = tr["release_latency"]
    print(f"{who} release latency: p50 {r['p50_ns']/1e3:.1f} us, p99 {r['p99_ns']/1e3:.1f} us, max {r['max_ns']/1e3:.1f} us; rt {tr['rt']['fifo']['status']}")
import csv
ctl = {int(r["release"]): int(r["controller_release_latency_ns"])
       for r in csv.DictReader(open(f"{out}/controller.csv"))}
for r in csv.DictReader(open(f"{out}/link.csv")):
    if r["command_state"] != "fresh":
        k = int(r["frame"])
        print(f"plant release {k}: command {k - 1} {r['command_state']} (applied {r['command_applied']}); "
              f"plant release latency {int(r['plant_release_latency_ns'])/1e6:.3f} ms, "
              f"controller release {k - 1} latency {ctl.get(k - 1, 0)/1e6:.3f} ms")
print(f"steal time during the run: {(s1 - s0) / hz:.2f} s (all CPUs)")
print(f"results in {out}")
PY
