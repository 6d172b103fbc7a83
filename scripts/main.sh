#!/usr/bin/env bash
# Set up, then run the main job: the whole pipeline on the CPU quick preset (collect, pretrain, BC,
# residual PPO, SB3 baseline, comparison) for LiftBottle, ending with the path of its report.
# Arguments go to recipes/pipeline.py (e.g. --out runs/other, --preset pipeline_paper).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m recipes.pipeline "$@"
