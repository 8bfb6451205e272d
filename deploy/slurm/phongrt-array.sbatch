#!/bin/bash
# phongrt as a Slurm job array: each array task renders one shard of the batch, and with TILES set a
# merge job, submitted by task 0 with --dependency=afterok on the whole array, joins every scene's
# tiles once all tasks succeeded. The array size is yours to choose on the command line and must be
# 0-(N-1) (a % throttle is fine); the shard is SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT.
#
#   PHONGRT=/opt/phongrt/bin/phongrt INPUTS=scenes OUTDIR=out \
#     sbatch --wait --array=0-2 deploy/slurm/phongrt-array.sbatch
#   TILES=4x4 INPUTS=big.toml OUTDIR=out/big sbatch --array=0-7 deploy/slurm/phongrt-array.sbatch
#
# Environment (exported to the job by sbatch's default --export=ALL):
#   PHONGRT  the binary (default: phongrt on PATH)
#   INPUTS   scene files, folders or job lists, separated by spaces (default: scenes)
#   OUTDIR   output folder, on a file system every node sees (default: out)
#   TILES    optional RxC or N: split every scene into tiles; the merge job writes OUTDIR/NAME.exr
#
# Resubmitting the same command after a failure, a time limit or an scancel resumes: --skip-existing
# skips every output that is complete and up to date. Exit codes are phongrt's: 0 done, 1 a scene
# failed (the others are rendered), 2 bad input (retrying cannot help), 130 stopped by a signal
# (Slurm's SIGTERM at the time limit or on scancel; nothing partial is written).
#SBATCH --job-name=phongrt
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%A_%a.out
set -euo pipefail

PHONGRT=${PHONGRT:-phongrt}
INPUTS=${INPUTS:-scenes}
OUTDIR=${OUTDIR:-out}
TILES=${TILES:-}
read -r -a inputs <<<"$INPUTS"

if [ "${PHONGRT_STEP:-}" = merge ]; then
  # Every scene whose tile (0, 0) is in OUTDIR, merged with its other tiles; merge checks that they
  # are one image's complete set.
  status=0
  while IFS= read -r -d '' first; do
    base=${first%.tile-0-0.exr}
    echo "merge: ${base}.exr"
    "$PHONGRT" merge "$base".tile-*.exr -o "$base.exr" || status=$?
  done < <(find "$OUTDIR" -name '*.tile-0-0.exr' -print0 | sort -z)
  exit "$status"
fi

if [ -z "${SLURM_ARRAY_TASK_ID:-}" ] || [ -z "${SLURM_ARRAY_TASK_COUNT:-}" ]; then
  echo "phongrt-array.sbatch: not an array task: submit with sbatch --array=0-(N-1)" >&2
  exit 2
fi
if [ "${SLURM_ARRAY_TASK_MIN:-0}" != 0 ] \
  || [ "${SLURM_ARRAY_TASK_MAX:-}" != "$((SLURM_ARRAY_TASK_COUNT - 1))" ]; then
  echo "phongrt-array.sbatch: the array must be 0-(N-1), got ${SLURM_ARRAY_TASK_MIN}-${SLURM_ARRAY_TASK_MAX} with ${SLURM_ARRAY_TASK_COUNT} tasks" >&2
  exit 2
fi

tiles=()
if [ -n "$TILES" ]; then
  tiles=(--tiles "$TILES")
  if [ "$SLURM_ARRAY_TASK_ID" = 0 ]; then
    # The batch script Slurm runs is a copy of this file; sbatch reads it now, before this job ends.
    # kill-on-invalid-dep: a failed or cancelled task cancels the merge instead of leaving it pending.
    merge_id=$(sbatch --parsable --job-name="${SLURM_JOB_NAME}-merge" \
      --dependency="afterok:${SLURM_ARRAY_JOB_ID}" --kill-on-invalid-dep=yes \
      --cpus-per-task=1 --output="%x-%j.out" --export="ALL,PHONGRT_STEP=merge" "$0")
    echo "merge job ${merge_id}: runs once every task of array ${SLURM_ARRAY_JOB_ID} succeeded"
  fi
fi

mkdir -p "$OUTDIR" # before phongrt: the tasks start at once, and each would create it
exec "$PHONGRT" batch "${inputs[@]}" -o "$OUTDIR" --skip-existing "${tiles[@]}" \
  --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}" \
  --threads "${SLURM_CPUS_PER_TASK:-1}"
