#!/usr/bin/env bash
# Idempotent set-up: a virtual environment in .venv/ with vtrl installed in editable mode.
# torch is pinned to 2.13.0, the CPU wheel these machines hold locally (an unpinned torch pulls a
# CUDA build of several GB); an already-installed torch is never upgraded.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.vtrl-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -c "import torch" 2>/dev/null || .venv/bin/python -m pip install --quiet "torch==2.13.0"
  .venv/bin/python -m pip install --quiet -e ".[test]"
  touch "$stamp"
fi
