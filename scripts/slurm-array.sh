#!/usr/bin/env bash
# iicurv on a cluster as a SLURM job array: every array task runs one shard of the same job in a
# shared job directory (on a file system all nodes see); the last shard to finish writes the
# output. A killed or preempted task is simply resubmitted: it resumes from the journal.
#
#   sbatch --array=1-16 scripts/slurm-array.sh scan.ply out.ply 1%,2% /shared/jobs/scan
#
#SBATCH --job-name=iicurv
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --requeue
set -euo pipefail
IN=$1 OUT=$2 RADII=$3 JOB=$4
N=${SLURM_ARRAY_TASK_COUNT:?run with sbatch --array=1-N}
K=${SLURM_ARRAY_TASK_ID:?run with sbatch --array=1-N}
# The memory budget leaves 1 GiB of the allocation for the page cache of the mapped files.
exec iicurv curvature "$IN" -o "$OUT" --radius "$RADII" --job "$JOB" --shard "$K/$N" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --memory 7GiB --progress json
