#!/usr/bin/env bash
# The comparison of docs/results/comparison.md: trains four agents on PA10AvoidRandom-v1 (about 40 min
# on a shared 2-core CPU), scores them and every controller on the paper, random and moving suites,
# and writes docs/results/comparison.md with its figures. Models and scores go to runs/comparison
# (not committed); running the script again loads what is finished and resumes what is not.
# Usage: scripts/run_comparison.sh [extra compare options]   (log: runs/comparison.log)
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p runs
exec .venv/bin/pa10-gym compare \
    --agents ppo-scratch:400000 ppo-residual:400000 sac-scratch:100000 sac-residual:100000 \
    --env PA10AvoidRandom-v1 --episodes 20 --paper-episodes 1 --seed 0 \
    --runs runs/comparison --docs docs/results "$@"
