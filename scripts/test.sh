#!/usr/bin/env bash
# Set up, then run the test suite (all tests, slow ones included) on both cores. Extra arguments go to
# pytest; VTRL_TEST_WORKERS=0 runs it in one process.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# One test per core (pytest-xdist); torch runs on one thread in each test (tests/conftest.py).
exec .venv/bin/python -m pytest -n "${VTRL_TEST_WORKERS:-2}" "$@"
