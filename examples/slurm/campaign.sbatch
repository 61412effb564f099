#!/usr/bin/env bash
# A campaign as a Slurm job array: one task per shard, each running its share of the plan on the
# cores Slurm gives it, then one merge job. Submit from the repository root (after
# `cargo build --release -p auvspeed`):
#
#   jid=$(sbatch --parsable examples/slurm/campaign.sbatch params/campaigns/table2.toml)
#   sbatch --dependency=afterok:$jid --wrap \
#     "target/release/auvspeed campaign merge out/campaign/shards/* --out out/campaign/table2"
#
# A shard that is cut off (time limit, preemption) resumes where it stopped when resubmitted:
# finished runs are in its runs.csv and are skipped.
#SBATCH --job-name=auvspeed-campaign
#SBATCH --array=1-8
#SBATCH --cpus-per-task=4
#SBATCH --time=00:30:00
#SBATCH --output=out/campaign/slurm-%A_%a.log
set -euo pipefail
plan="${1:?usage: sbatch examples/slurm/campaign.sbatch PLAN.toml}"
k="${SLURM_ARRAY_TASK_ID:?not in a Slurm array}"
n="${SLURM_ARRAY_TASK_COUNT:?not in a Slurm array}"
# AUVSPEED (the binary) and SHARDS (the folder of the shard folders) can be set in the environment
# sbatch is called from (tests/cluster/slurm.sh does); they default to the paths above.
exec "${AUVSPEED:-target/release/auvspeed}" campaign "$plan" --quiet --no-figures \
  --shard "$k/$n" --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "${SHARDS:-out/campaign/shards}/$k-of-$n"
