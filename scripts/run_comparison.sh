#!/usr/bin/env bash
# A quick comparison (one training seed, 20 scenarios per suite; not the published study, which is
# `pa10-gym study --config configs/study.toml`, docs/results/comparison.md): trains four agents on
# PA10AvoidRandom-v1, scores them and every controller on the paper, random and moving suites,
# and writes outputs/quick-comparison/comparison.md with its figures. Models and scores go to
# runs/comparison (not committed); running the script again loads what is finished and resumes what is not.
# Usage: scripts/run_comparison.sh [extra compare options]   (log: runs/comparison.log)
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p runs
exec .venv/bin/pa10-gym compare \
    --agents ppo-scratch:400000 ppo-residual:400000 sac-scratch:100000 sac-residual:100000 \
    --env PA10AvoidRandom-v1 --episodes 20 --paper-episodes 1 --seed 0 \
    --runs runs/comparison --docs outputs/quick-comparison "$@"
