#!/bin/sh
# A dct-bench campaign as a Slurm job array: one task per shard, K = SLURM_ARRAY_TASK_ID.
#   sbatch deploy/slurm/campaign.sbatch                # from the repository, after cargo build --release
#   sbatch --dependency=afterok:JOBID --wrap "target/release/dct-bench merge runs/merged runs/shard-*"
# Keep --array's size and SHARDS equal (0-based: --array=0-3 is 4 shards).
#SBATCH --job-name=dct-campaign
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --mem=1G
#SBATCH --time=01:00:00
#SBATCH --output=runs/slurm-%A_%a.out
set -eu
export CAMPAIGN="${CAMPAIGN:-bench-configs/campaigns/paper_crossing_preselect.toml}"
export SHARDS="${SHARDS:-4}"
export OUT="${OUT:-runs}"
export DCT_BENCH="${DCT_BENCH:-target/release/dct-bench}"
# One worker per CPU Slurm gave the task.
export JOBS="${SLURM_CPUS_PER_TASK:-}"
# sbatch runs a copy of this script from its spool: work from where it was submitted.
cd "${SLURM_SUBMIT_DIR:-.}"
exec sh deploy/shard-entrypoint.sh
