#!/usr/bin/env bash
# A Slurm array of gsnav evaluation shards: task i of n runs `gsnav eval --shard i/n` and
# records its episodes; merge afterwards with `gsnav eval-merge` (docs/cluster.md).
#   sbatch --array=0-15 tools/cluster/slurm_eval.sh eval.json.gz results/
#SBATCH --job-name=gsnav-eval
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=12:00:00
#SBATCH --output=gsnav-eval-%A_%a.log
set -euo pipefail
episodes=${1:?usage: slurm_eval.sh EPISODES OUT_DIR [gsnav eval flags...]}
out=${2:?usage: slurm_eval.sh EPISODES OUT_DIR [gsnav eval flags...]}
shift 2
i=${SLURM_ARRAY_TASK_ID:?run as a Slurm array job}
n=${SLURM_ARRAY_TASK_COUNT:?run as a Slurm array job}
mkdir -p "$out/recordings"
# --resume: a requeued task keeps the episodes it finished and runs the rest.
gsnav eval --episodes "$episodes" --shard "$i/$n" --out "$out/shard_$i.jsonl" --record-dir "$out/recordings" --resume "$@"
