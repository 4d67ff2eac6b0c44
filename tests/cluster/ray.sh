#!/usr/bin/env bash
# A real two-process Ray cluster on loopback: a head (`ray start --head`) and a worker node
# joining it (`ray start --address`), one CPU each, in a network namespace of their own that
# has only the loopback interface (`unshare --net`, so every address is 127.0.0.1 and nothing
# leaves the machine). tests/cluster/ray_sweep.py then runs a 16-point sweep on the cluster,
# SIGKILLs the worker node mid-sweep and compares the rows with the local sweep bit for bit.
# The cluster is stopped at the end (`ray stop --force`). Needs root (the namespace) and a
# Python environment with ray and forcetrack installed.
#
#   bash tests/cluster/ray.sh path/to/venv/bin/python
set -euo pipefail
cd "$(dirname "$0")/../.."
python=$(realpath -s "$1")
bin=$(dirname "$python")
if [ -z "${FORCETRACK_NETNS:-}" ]; then
  exec unshare --net env FORCETRACK_NETNS=1 bash "$0" "$python"
fi
ip link set lo up
t0=$SECONDS
stage() { echo "-- ray [$((SECONDS - t0)) s] $*"; }

work=$(mktemp -d /tmp/forcetrack-ray.XXXXXX)
# Offline: token auth (on since Ray 2.59) off, a throwaway home and temp folder.
export RAY_AUTH_MODE=disabled HOME="$work/home"
mkdir -p "$HOME"
head_port=6380
worker_port=6390
opts=(--node-ip-address=127.0.0.1 --num-cpus=1 --disable-usage-stats
  --object-store-memory=100000000 --temp-dir="$work/ray")
on_exit() {
  local rc=$?
  [ "$rc" -ne 0 ] && tail -n 40 "$work"/*.log 2>/dev/null
  "$bin/ray" stop --force >/dev/null 2>&1 || true
  exit "$rc"
}
trap on_exit EXIT

stage "ray start --head (127.0.0.1:$head_port)"
"$bin/ray" start --head --port="$head_port" --include-dashboard=false "${opts[@]}" >"$work/head.log" 2>&1
stage "ray start --address=127.0.0.1:$head_port (the worker node, raylet port $worker_port)"
"$bin/ray" start --address="127.0.0.1:$head_port" --node-manager-port="$worker_port" \
  "${opts[@]}" >"$work/worker.log" 2>&1
stage "the sweep"
"$python" tests/cluster/ray_sweep.py --address "127.0.0.1:$head_port" \
  --worker-port "$worker_port" --out "$work/out"
stage "done: the two-node Ray gives the local sweep's rows bit for bit, after the kill"
