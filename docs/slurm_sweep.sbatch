#!/bin/bash
# A forcetrack sweep as a Slurm job array: each array task runs one shard of the sweep's
# fixed point list on the cores of its node; a dependent job merges the shards.
#
#   bash docs/slurm_sweep.sbatch     # submits the array, and the merge job after it
#   sbatch docs/slurm_sweep.sbatch   # the array alone; then, when it is done:
#                                    #   forcetrack sweep merge results/shard_* --out results/merged
#
# Edit SWEEP, the array size (--array=0-(N-1), %10 = at most 10 tasks at once) and the
# resources, or override them at submission (`sbatch --array=0-3 --cpus-per-task=1 ...`:
# command-line options win over these lines). The job inherits the submitting shell's
# environment: SWEEP (the sweep file), FORCETRACK (the binary), RESULTS (the output folder,
# default results/) and SWEEP_ARGS (more `forcetrack sweep` options, e.g. "--duration 2").
# tests/cluster/slurm.sh runs this file on a real one-node Slurm, with a kill and a requeue. Group work: each task should run many points (a few minutes or more), not one.
# Every task must run the same forcetrack build on the same sweep file; `sweep merge`
# refuses shards whose sweep hash differs, and names duplicate or missing points.
#SBATCH --job-name=forcetrack-sweep
#SBATCH --array=0-7%10
#SBATCH --cpus-per-task=8
#SBATCH --mem=4G
#SBATCH --time=01:00:00
#SBATCH --output=results/logs/shard_%a.out

set -euo pipefail
SWEEP=${SWEEP:-assets/sweeps/fig10_gains.toml}
FORCETRACK=${FORCETRACK:-forcetrack}   # or target/release/forcetrack
RESULTS=${RESULTS:-results}
read -r -a EXTRA <<<"${SWEEP_ARGS:-}"
mkdir -p "$RESULTS/logs"

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    # Not inside an array task: submit the array, then the merge once every task is done.
    array=$(sbatch --parsable "$0")
    sbatch --dependency=afterok:"$array" --job-name=forcetrack-sweep-merge \
        --output="$RESULTS/logs/merge.out" \
        --wrap="$FORCETRACK sweep merge $RESULTS/shard_* --out $RESULTS/merged"
    echo "submitted array $array and its merge"
    exit 0
fi

# Slurm's task ids are 0-based, forcetrack's shards 1-based. --resume: a requeued or
# resubmitted task continues its shard from $RESULTS/shard_<id>/rows.jsonl (a first run finds
# none and runs every point); `forcetrack sweep status results/` shows the progress. SIGTERM
# (a time limit, a preemption) stops it with the finished rows kept; so does a SIGKILL.
"$FORCETRACK" sweep "$SWEEP" \
    --shard "$((SLURM_ARRAY_TASK_ID + 1))/$SLURM_ARRAY_TASK_COUNT" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" \
    --quiet \
    --resume \
    "${EXTRA[@]}" \
    --out "$RESULTS/shard_$SLURM_ARRAY_TASK_ID"
