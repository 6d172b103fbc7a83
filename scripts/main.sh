#!/usr/bin/env bash
# Set up, then run the main job: expert episodes of every task, a video and a summary under runs/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m recipes.demo "$@"
