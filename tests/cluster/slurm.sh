#!/usr/bin/env bash
# A real one-node Slurm inside this machine runs docs/slurm_sweep.sbatch as a job array over a
# 16-point sweep, twice, and checks the merged rows against the local `forcetrack sweep` of the
# same file, bit for bit:
#   1. the array as submitted;
#   2. the array with one task SIGKILLed midway (`scancel --signal=KILL`), then requeued
#      (`scontrol requeue`): the task resumes from its rows.jsonl.
# Installs Debian's slurm-wlm and munge if missing, writes its own slurm.conf (no cgroups, no
# accounting), starts munged, slurmctld and slurmd as background processes and stops them by
# their process ids at the end. The cluster runs in a network namespace of its own that has
# only the loopback interface (`unshare --net`): every daemon talks over 127.0.0.1 and
# nothing can leave the machine. Needs root (munge's key, the namespace).
#
#   bash tests/cluster/slurm.sh [path/to/forcetrack]     # default target/release/forcetrack
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$PWD
ft=$(realpath "${1:-target/release/forcetrack}")
t0=$SECONDS
stage() { echo "-- slurm [$((SECONDS - t0)) s] $*"; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  stage "installing slurm-wlm and munge"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi
if [ -z "${FORCETRACK_NETNS:-}" ]; then
  exec unshare --net env FORCETRACK_NETNS=1 bash "$0" "$ft"
fi
ip link set lo up
# Slurm resolves its listening address with getaddrinfo(AI_ADDRCONFIG), which counts no
# IPv4 address but 127.0.0.1 as configured: a second loopback address makes it answer.
ip addr add 127.0.0.2/8 dev lo

work=$(mktemp -d /tmp/forcetrack-slurm.XXXXXX)
chmod 755 "$work"
pids=()
stop_daemons() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null || true
  done
}
on_exit() {
  local rc=$?
  if [ "$rc" -ne 0 ]; then
    echo "-- slurm: failed ($rc); the daemons' logs:"
    tail -n 30 "$work"/slurmctld.log "$work"/slurmd.log 2>/dev/null || true
    tail -n 30 "$work"/run*/results/logs/* 2>/dev/null || true
  fi
  stop_daemons
  exit "$rc"
}
trap on_exit EXIT

stage "munge: a fresh key, munged as user munge"
mkdir -p /run/munge /var/lib/munge /var/log/munge /etc/munge
chown munge:munge /run/munge /var/lib/munge /var/log/munge /etc/munge
chmod 755 /run/munge
if [ ! -s /etc/munge/munge.key ]; then
  mungekey --create --keyfile /etc/munge/munge.key
fi
chown munge:munge /etc/munge/munge.key
chmod 0400 /etc/munge/munge.key
setpriv --reuid=munge --regid=munge --init-groups munged --foreground >"$work/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do munge -n </dev/null >/dev/null 2>&1 && break; sleep 0.1; done
munge -n </dev/null | unmunge >/dev/null

host=$(hostname -s)
cpus=$(nproc)
mem=$(slurmd -C | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p')
mem=$((mem > 2048 ? mem - 1024 : mem))
mkdir -p "$work/state" "$work/spool"
export SLURM_CONF="$work/slurm.conf"
cat >"$SLURM_CONF" <<EOF
# forcetrack's one-node CI cluster (tests/cluster/slurm.sh)
ClusterName=forcetrack-ci
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SlurmdParameters=config_overrides
ReturnToService=2
KillWait=5
# A requeued job may start again after the credential lifetime (120 s by default).
AuthInfo=cred_expire=10
MinJobAge=600
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus Sockets=1 CoresPerSocket=$cpus ThreadsPerCore=1 RealMemory=$mem State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

stage "slurmctld and slurmd ($host: $cpus CPUs, $mem MB)"
slurmctld -D -i >"$work/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D >"$work/slurmd.out" 2>&1 &
pids+=($!)
for _ in $(seq 100); do
  state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
  [ "$state" = idle ] && break
  sleep 0.2
done
sinfo

# The sweep: 16 points (4 x 4) of fig10, the whole 10 s of each run.
sweep="$work/grid16.toml"
cat >"$sweep" <<EOF
scenario = "$root/assets/scenarios/fig10.toml"
metric = "max_force_error_motion_n"
[grid]
"task.desired_force" = [20.0, 30.0, 40.0, 50.0]
"controller.kf" = [500.0, 750.0, 1000.0, 1250.0]
EOF
duration=10
stage "the local sweep (the reference)"
"$ft" sweep "$sweep" --duration "$duration" --jobs "$cpus" --quiet --out "$work/local" >/dev/null

# Submits the 4-task array from folder $1 (one CPU a task); prints the array's job id.
submit() {
  mkdir -p "$1/results/logs"
  (cd "$1" && SWEEP="$sweep" FORCETRACK="$ft" SWEEP_ARGS="--duration $duration" \
    sbatch --parsable --array=0-3 --cpus-per-task=1 --mem=256M --time=10 \
    --output="$1/results/logs/shard_%a.out" "$root/docs/slurm_sweep.sbatch")
}
# Waits until no task of array $1 is pending or running.
wait_array() {
  for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$1" -o %i 2>/dev/null)" ] && return 0
    sleep 0.5
  done
  echo "array $1 still queued after 300 s"; squeue; return 1
}
rows_of() {
  local n
  n=$(grep -c '"row"' "$1/rows.jsonl" 2>/dev/null) || true
  echo "${n:-0}"
}
# The state lines of a job (or array).
show() {
  scontrol -o show job "$1" | sed -E 's/.*ArrayJobId=([0-9]+) ArrayTaskId=([0-9]+).* JobState=([A-Z_]+).* Restarts=([0-9]+).*/   task \1_\2: \3, restarts \4/' | sort
}
# Merges run folder $1's shards and compares with the local sweep, byte for byte.
merge_and_compare() {
  "$ft" sweep merge "$1"/results/shard_* --out "$1/results/merged" >/dev/null
  for f in sweep.json sweep.csv; do
    cmp "$work/local/$f" "$1/results/merged/$f"
  done
  python3 - "$work/local/sweep.json" "$1/results/merged/sweep.json" <<'EOF'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:])
assert len(a["rows"]) == len(b["rows"]) == 16, (len(a["rows"]), len(b["rows"]))
assert a["rows"] == b["rows"]
print(f"   {len(b['rows'])} rows, identical to the local sweep (sweep.json and sweep.csv, cmp)")
EOF
}

stage "run 1: the array"
run1="$work/run1"
job=$(submit "$run1")
echo "   array job $job"
wait_array "$job"
show "$job"
merge_and_compare "$run1"

stage "run 2: the array, task 1 SIGKILLed midway, then requeued"
run2="$work/run2"
job=$(submit "$run2")
echo "   array job $job"
shard1="$run2/results/shard_1"
for _ in $(seq 1200); do
  n=$(rows_of "$shard1")
  [ "$n" -ge 1 ] && break
  sleep 0.05
done
[ "$n" -ge 1 ] && [ "$n" -lt 4 ] || { echo "task 1 not midway: $n rows"; exit 1; }
scancel --signal=KILL "${job}_1"
for _ in $(seq 200); do
  st=$(scontrol show job "${job}_1" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p')
  case $st in RUNNING | COMPLETING) sleep 0.1 ;; *) break ;; esac
done
killed=$(rows_of "$shard1")
echo "   task ${job}_1 SIGKILLed with $n of its 4 rows logged; state $st, $killed rows on disk"
[ "$killed" -ge "$n" ] || { echo "rows lost in the kill"; exit 1; }
[ "$killed" -lt 4 ] || { echo "the kill came too late: the task had finished"; exit 1; }
"$ft" sweep status "$run2/results" | sed 's/^/   /'
scontrol requeue "${job}_1"
echo "   requeued ${job}_1"
wait_array "$job"
show "$job"
grep -q "Restarts=[1-9]" <(scontrol show job "${job}_1") || { echo "task 1 never restarted"; exit 1; }
lines=$(wc -l <"$shard1/rows.jsonl")
[ "$lines" -eq 5 ] || { echo "shard 1's log has $lines lines, not its header and 4 rows"; exit 1; }
echo "   the requeued task resumed: shard 1's log holds its header and 4 rows, each once"
merge_and_compare "$run2"
start=$(date +%s.%N)
"$ft" sweep "$sweep" --duration "$duration" --jobs 1 --quiet --resume --out "$work/local" >/dev/null
echo "   resume overhead (--resume of the finished local sweep, all 16 rows logged):" \
  "$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.3f} s')" "$start" "$(date +%s.%N)")"
stage "done: both arrays give the local sweep's rows bit for bit"
