#!/bin/bash
# One task of the "predict + evaluate the WOMD validation split" job array: task I predicts
# shard I/N of the scenes and scores its part of the submission against its part of the ground
# truth. Submit with deploy/slurm/submit (which also queues the merge step), or by hand:
#
#   sbatch --array=0-15 --export=ALL,CHECKPOINT=...,DATA=...,OUT=... predict-evaluate.sbatch
#
# redmotion reads SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT (and _MIN, _STEP) itself, so
# the command lines carry no --shard. A requeued or resubmitted task whose outputs exist does
# nothing; a task killed mid-way left no partial file (outputs are renamed into place).
#SBATCH --job-name=redmotion-val
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --output=logs/%x-%A_%a.out
set -euo pipefail
: "${CHECKPOINT:?set CHECKPOINT (a training run, checkpoint folder or weights file)}"
: "${DATA:?set DATA (the validation Scenario TFRecords, e.g. /data/womd/validation)}"
: "${OUT:?set OUT (a shared folder for the shard outputs)}"
: "${ACCOUNT:?set ACCOUNT (your WOMD challenge account e-mail)}"
: "${AFFILIATION:?set AFFILIATION}"
REDMOTION=${REDMOTION:-redmotion}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-8}
mkdir -p "$OUT"
# The shard redmotion picks from the array variables (task ids MIN, MIN+STEP, ...), for the
# name of the file `predict` writes.
shard=$(( (SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}) / ${SLURM_ARRAY_TASK_STEP:-1} ))
suffix=$(printf '%05d-of-%05d' "$shard" "$SLURM_ARRAY_TASK_COUNT")

"$REDMOTION" predict --checkpoint "$CHECKPOINT" ${MODEL:+--model "$MODEL"} --data "$DATA" \
    --out "$OUT/preds.binproto" --account "$ACCOUNT" --affiliation "$AFFILIATION" \
    --method "${METHOD:-redmotion}"
"$REDMOTION" evaluate --scenarios "$DATA" --submission "$OUT/preds-$suffix.binproto" \
    --state "$OUT/metrics.state"
