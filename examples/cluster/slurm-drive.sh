#!/usr/bin/env bash
# A Slurm job array that runs one drive (or dataset) over N shards into shared storage:
#
#   sbatch --array=0-15 examples/cluster/slurm-drive.sh            (16 shards)
#   sbatch --dependency=afterok:<array job id> examples/cluster/merge.sh
#
# Each array task takes the frames at positions p with p % N == task id (dlf-batch --shard),
# writes them atomically into OUT and skips frames a previous attempt finished, so a failed
# or pre-empted task can simply be resubmitted. Outside Slurm the script runs one shard
# locally (SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT set by hand), which is how the
# project's tests run it.
#SBATCH --job-name=dlf-drive
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=08:00:00
#SBATCH --output=dlf-drive-%A_%a.log
set -euo pipefail
DLF_BIN=${DLF_BIN:-/opt/deeplidarflow/bin}            # where dlf-batch is installed
SOURCE=${SOURCE:---kitti_raw /shared/kitti_raw/2011_09_26/2011_09_26_drive_0005_sync}
OUT=${OUT:-/shared/results/2011_09_26_drive_0005}
METHODS=${METHODS:-conventional,conventional_refined}
TASK=${SLURM_ARRAY_TASK_ID:?set SLURM_ARRAY_TASK_ID (0-based shard index)}
COUNT=${SLURM_ARRAY_TASK_COUNT:?set SLURM_ARRAY_TASK_COUNT (number of shards)}
THREADS=${SLURM_CPUS_PER_TASK:-2}
RUN=()
if [ -n "${SLURM_JOB_ID:-}" ] && command -v srun > /dev/null; then RUN=(srun); fi
# shellcheck disable=SC2086  # SOURCE holds a flag and its value
"${RUN[@]}" "$DLF_BIN/dlf-batch" $SOURCE --out "$OUT" --methods "$METHODS" \
  --shard "$TASK" --num_shards "$COUNT" --threads "$THREADS" --progress=false ${EXTRA_FLAGS:-}
