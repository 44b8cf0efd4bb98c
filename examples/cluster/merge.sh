#!/usr/bin/env bash
# The merge step after every shard of slurm-drive.sh or k8s-indexed-job.yaml has finished:
# checks that every frame of the drive is complete in OUT (exit 1 naming the first incomplete
# frame otherwise) and, for a dataset root with ground truth, writes the table over all frames
# (OUT/metrics.md, OUT/metrics.json). Same variables as slurm-drive.sh.
#SBATCH --job-name=dlf-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
set -euo pipefail
DLF_BIN=${DLF_BIN:-/opt/deeplidarflow/bin}
SOURCE=${SOURCE:---kitti_raw /shared/kitti_raw/2011_09_26/2011_09_26_drive_0005_sync}
OUT=${OUT:-/shared/results/2011_09_26_drive_0005}
METHODS=${METHODS:-conventional,conventional_refined}
# shellcheck disable=SC2086
"$DLF_BIN/dlf-batch" $SOURCE --out "$OUT" --methods "$METHODS" --evaluate_only --progress=false
