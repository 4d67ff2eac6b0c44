#!/bin/bash
# A forcetrack sweep as a Slurm job array: each array task runs one shard of the sweep's
# fixed point list on the cores of its node; a dependent job merges the shards.
#
#   bash docs/slurm_sweep.sbatch     # submits the array, and the merge job after it
#   sbatch docs/slurm_sweep.sbatch   # the array alone; then, when it is done:
#                                    #   forcetrack sweep merge results/shard_* --out results/merged
#
# Edit SWEEP, the array size (--array=0-(N-1), %10 = at most 10 tasks at once) and the
# resources. Group work: each task should run many points (a few minutes or more), not one.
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
mkdir -p results/logs

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    # Not inside an array task: submit the array, then the merge once every task is done.
    array=$(sbatch --parsable "$0")
    sbatch --dependency=afterok:"$array" --job-name=forcetrack-sweep-merge \
        --output=results/logs/merge.out \
        --wrap="$FORCETRACK sweep merge results/shard_* --out results/merged"
    echo "submitted array $array and its merge"
    exit 0
fi

# Slurm's task ids are 0-based, forcetrack's shards 1-based. --resume: a requeued or
# resubmitted task continues its shard from results/shard_<id>/rows.jsonl (a first run finds
# none and runs every point); `forcetrack sweep status results/` shows the progress.
"$FORCETRACK" sweep "$SWEEP" \
    --shard "$((SLURM_ARRAY_TASK_ID + 1))/$SLURM_ARRAY_TASK_COUNT" \
    --jobs "${SLURM_CPUS_PER_TASK:-1}" \
    --quiet \
    --resume \
    --out "results/shard_$SLURM_ARRAY_TASK_ID"
