#!/usr/bin/env bash
# Idempotent set-up: a virtual environment in .venv/ with vtrl installed in editable mode.
# torch is pinned to 2.13.0, the CPU wheel these machines hold locally (an unpinned torch pulls a
# CUDA build of several GB); an already-installed torch is never upgraded. The C extension
# envs._sensor (the gel sensor's per-step kernel, envs/_sensor.c) is built in place, and rebuilt
# whenever its source or setup.py is newer than its stamp: it needs a C compiler.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
cc=$(.venv/bin/python -c "import sysconfig; print((sysconfig.get_config_var('CC') or 'cc').split()[0])")
if ! command -v "${CC:-$cc}" >/dev/null 2>&1; then
  echo "setup.sh: expected a C compiler to build envs._sensor (envs/_sensor.c), found none ('${CC:-$cc}' is not on PATH);" >&2
  echo "  fix: install one (Debian/Ubuntu: apt-get install gcc), or set CC to a compiler, and rerun scripts/setup.sh" >&2
  exit 1
fi
stamp=.venv/.vtrl-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -c "import torch" 2>/dev/null || .venv/bin/python -m pip install --quiet "torch==2.13.0"
  .venv/bin/python -m pip install --quiet -e ".[test]"
  touch "$stamp"
fi
sensor_stamp=build/.sensor-built  # per checkout (build/ is git-ignored; .venv may be shared)
if [ ! -f "$sensor_stamp" ] || [ envs/_sensor.c -nt "$sensor_stamp" ] || [ setup.py -nt "$sensor_stamp" ]; then
  .venv/bin/python setup.py --quiet build_ext --inplace --force
  .venv/bin/python -c "import envs._sensor"
  mkdir -p build && touch "$sensor_stamp"
fi
