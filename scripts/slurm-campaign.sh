#!/usr/bin/env bash
# Run a dfac campaign through Slurm on this machine: install Slurm and MUNGE from Debian's
# packages (when missing), start a single-node cluster (slurmctld + slurmd, this host's cores
# and memory, partition "debug"), write the campaign's sbatch scripts with
# `dfac campaign slurm`, submit the job array and its dependent merge job, wait for them and
# print the merged campaign.md's head; then run the same campaign locally and check that the
# merged result equals it run for run (command hashes, every row but the wall time,
# campaign.md). The daemons this script started are stopped at the end (KEEP_CLUSTER=1 leaves
# them running). Here: 2 min 18 s from a fresh folder for the default (100 x 6 h runs, 4
# array tasks on this 2-core machine, the local run included).
#
#   scripts/slurm-campaign.sh [CAMPAIGN.toml] [ARRAY_TASKS]
#   (default: campaigns/dispersions.toml, 4 tasks; results in runs/slurm-<name>/merged)
#
# Needs root (apt-get, /etc/slurm, the daemons), as on this project's machines.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
campaign=$(realpath "${1:-$root/campaigns/dispersions.toml}")
array=${2:-4}
name=$(sed -n 's/^name *= *"\(.*\)".*/\1/p' "$campaign" | head -n1)
work=${SLURM_CAMPAIGN_DIR:-$root/runs/slurm-$name}
timeout_s=${SLURM_CAMPAIGN_TIMEOUT_S:-3600}
host=$(hostname -s)

say() { echo "slurm-campaign: $*"; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge (Debian packages)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurm-wlm munge >/dev/null
fi

started=()
cleanup() {
    if [ "${KEEP_CLUSTER:-0}" = 1 ]; then
        say "cluster left running (KEEP_CLUSTER=1)"
        return
    fi
    for pidfile in "${started[@]}"; do
        if [ -s "$pidfile" ]; then
            kill "$(cat "$pidfile")" 2>/dev/null || true
        fi
    done
}
trap cleanup EXIT

# MUNGE: the key the package made (or a new one), the daemon.
if [ ! -s /etc/munge/munge.key ]; then
    mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 0400 /etc/munge/munge.key
fi
mkdir -p /run/munge && chown munge:munge /run/munge
if ! munge -n >/dev/null 2>&1; then
    say "starting munged"
    runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid
    started+=(/run/munge/munged.pid)
    for _ in $(seq 50); do munge -n >/dev/null 2>&1 && break; sleep 0.1; done
fi

# Slurm: one node with this host's CPUs and 90 % of its memory.
cpus=$(nproc)
mem_mb=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat >/etc/slurm/slurm.conf <<EOF
# Written by dfac scripts/slurm-campaign.sh: a single-node cluster.
ClusterName=dfac
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
if ! scontrol ping 2>/dev/null | grep -q UP; then
    say "starting slurmctld"
    slurmctld
    started+=(/run/slurmctld.pid)
fi
if ! pgrep -x slurmd >/dev/null; then
    say "starting slurmd"
    slurmd
    started+=(/run/slurmd.pid)
fi
for _ in $(seq 100); do
    state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
    case "$state" in
        idle* | mixed* | allocated*) break ;;
        down* | drained*) scontrol update nodename="$host" state=resume 2>/dev/null || true ;;
    esac
    sleep 0.2
done
say "node $host: ${state:-unknown}, $cpus CPUs, $mem_mb MB"

# The campaign: scripts, submission, wait.
(cd "$root" && cargo build --release --quiet)
"$root/target/release/dfac" campaign slurm "$campaign" --array "$array" --partition debug --out "$work"
out=$(bash "$work/slurm/submit.sh")
echo "$out"
merge_job=$(echo "$out" | sed -n 's/.*merge job \([0-9]*\).*/\1/p')
t0=$(date +%s)
while squeue -h -j "$merge_job" 2>/dev/null | grep -q .; do
    if [ $(($(date +%s) - t0)) -gt "$timeout_s" ]; then
        say "timed out after $timeout_s s; jobs:"
        squeue
        exit 1
    fi
    sleep 2
done
if [ ! -s "$work/merged/campaign.md" ]; then
    say "the merge job left no campaign.md; logs in $work/logs:"
    tail -n 20 "$work"/logs/*.out || true
    exit 1
fi
say "merged results in $work/merged"
sed -n '1,12p' "$work/merged/campaign.md"

# The same campaign run locally (all cores): the merged result must equal it run for run.
say "the same campaign locally, for comparison"
rm -rf "$work/local"
"$root/target/release/dfac" campaign "$campaign" --quiet --out "$work/local"
python3 - "$work/local" "$work/merged" <<'PY'
import csv, sys
local, merged = sys.argv[1], sys.argv[2]
def rows(d):
    with open(f"{d}/results.csv") as f:
        return {r["index"]: r for r in csv.DictReader(f)}
a, b = rows(local), rows(merged)
assert a.keys() == b.keys(), f"indices differ: {sorted(set(a) ^ set(b))}"
diff = [i for i in a if a[i]["command_hash"] != b[i]["command_hash"]]
assert not diff, f"command hashes differ at indices {diff}"
# Every column but the wall time is a function of the campaign file and the index.
cols = [c for c in next(iter(a.values())) if c != "wall_time_s"]
other = [(i, c) for i in a for c in cols if a[i][c] != b[i][c]]
assert not other, f"rows differ: {other[:5]}"
md = [open(f"{d}/campaign.md").read() for d in (local, merged)]
assert md[0] == md[1], "campaign.md differs"
print(f"slurm-campaign: merged = local: {len(a)} runs, same command hashes and rows, campaign.md identical")
PY
