#!/bin/bash
# The merge step after every task of predict-evaluate.sbatch succeeded (deploy/slurm/submit
# queues it with --dependency=afterok): the upload archive and the metrics of the whole split,
# bit-identical to one process. Fails, naming them, if any shard's outputs are missing.
#SBATCH --job-name=redmotion-merge
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=00:30:00
#SBATCH --output=logs/%x-%j.out
set -euo pipefail
: "${OUT:?}" "${SHARDS:?set SHARDS (the array size N)}"
REDMOTION=${REDMOTION:-redmotion}
n=$(printf '%05d' "$SHARDS")
"$REDMOTION" merge-submission "$OUT"/preds-*-of-"$n".binproto --out "$OUT/submission.tar.gz"
"$REDMOTION" merge-metrics "$OUT"/metrics-*-of-"$n".state --json "$OUT/metrics.json" \
    | tee "$OUT/metrics.txt"
