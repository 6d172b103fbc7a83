#!/usr/bin/env bash
# Mutation testing, a measurement (not CI): for each MODULE (a source file), mutmut mutates it and runs
# only the tests that cover it, then this prints "mutation score: K/N" (K mutants killed of N).
#
#   scripts/mutation.sh encoders/losses.py vtrl/report.py
#   scripts/mutation.sh            # every module in TESTS below
#
# Each module runs in a copy of the working tree under ${MUTATION_DIR:-/tmp/vtrl-mutation}/<module>/, one
# worker at a time (MUTATION_WORKERS, default 1), torch on one thread. The survivors of a module are listed
# before its score (`mutmut show NAME` in its folder shows the diff). MUTANTS="glob ..." checks only the
# mutants whose names match (e.g. "vtrl.report.x_summarize*"); N then counts those. mutmut comes with the
# dev extras (pip install -e ".[dev]"), or from MUTMUT_PATH (a folder on PYTHONPATH that holds it).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
PY=${PYTHON:-$root/.venv/bin/python}

# module -> the tests that cover it (a run takes minutes, not hours)
declare -A TESTS=(
  [encoders/losses.py]="tests/encoders/test_losses.py tests/encoders/test_model.py"
  [encoders/stage1.py]="tests/encoders/test_losses.py tests/encoders/test_model.py"
  [encoders/stage2.py]="tests/encoders/test_losses.py tests/encoders/test_model.py"
  [vtrl/rl/residual.py]="tests/rl/test_residual.py"
  [vtrl/rl/return_scaler.py]="tests/rl/test_ppo.py::test_return_scaler_matches_a_direct_computation"
  # the PPO update only: MUTANTS='recipes.rl.x*Learner*' (the rest of the recipe trains: tests/rl/test_ppo.py)
  [recipes/rl.py]="tests/rl/test_ppo_update.py"
  [vtrl/data/dataset.py]="tests/data/test_dataset.py"
  [vtrl/data/samplers.py]="tests/data/test_samplers.py"
  [vtrl/evaluation.py]="tests/vtrl/test_evaluation.py"
  [vtrl/report.py]="tests/vtrl/test_report.py tests/vtrl/test_comparison.py"
  # the Python part of the sensor only: mutmut cannot mutate the C kernel (envs/_sensor.c)
  [envs/tactile.py]="tests/envs/test_tactile.py tests/envs/test_gel.py tests/envs/test_sensor_kernel.py"
  [envs/shear.py]="tests/envs/test_shear.py tests/envs/test_tactile.py"
)

modules=("$@")
[ ${#modules[@]} -gt 0 ] || modules=("${!TESTS[@]}")
for module in "${modules[@]}"; do
  tests=${TESTS[$module]:-}
  if [ -z "$tests" ]; then
    echo "no tests listed for $module: expected one of ${!TESTS[*]}; add it to TESTS in $0" >&2
    exit 2
  fi
  work=${MUTATION_DIR:-/tmp/vtrl-mutation}/${module//\//_}
  rm -rf "$work" && mkdir -p "$work"
  # the working tree as it is (tracked and untracked, not ignored), without the virtualenv, and the sensor's C
  # extension built from it (git-ignored): without it the tests would import whatever build the virtualenv's
  # editable install points at, perhaps of another checkout's kernel
  git ls-files -co --exclude-standard -z | grep -zv '^\.venv' | tar -c --null -T - | tar -x -C "$work"
  so=(envs/_sensor*.so)
  if [ ! -e "${so[0]}" ] || [ envs/_sensor.c -nt "${so[0]}" ]; then
    echo "expected envs/_sensor*.so built from envs/_sensor.c here, found ${so[0]} missing or older than the source:" \
         "run $PY setup.py --quiet build_ext --inplace, then rerun" >&2
    exit 2
  fi
  cp "${so[@]}" "$work/envs/"
  selection=$(printf '    %s\n' $tests)
  # mutants/ holds a copy of every package (the tests import them all); only MODULE is mutated.
  cat >> "$work/pyproject.toml" <<EOF

[tool.mutmut]
source_paths = ["envs", "encoders", "vtrl", "recipes"]
only_mutate = ["$module"]
pytest_add_cli_args = ["-p", "no:cacheprovider", "-p", "no:timeout", "-q"]
pytest_add_cli_args_test_selection = [$(printf '"%s", ' $tests)]
process_isolation = "forkserver"
use_git_change_detection = false
EOF
  echo "== $module: tests $tests"
  (cd "$work" && OMP_NUM_THREADS=1 PYTHONPATH="$work${MUTMUT_PATH:+:$MUTMUT_PATH}" \
     "$PY" -m mutmut run --max-children "${MUTATION_WORKERS:-1}" ${MUTANTS:-} > mutmut.log 2>&1) || {
    echo "mutmut failed on $module: see $work/mutmut.log" >&2; tail -20 "$work/mutmut.log" >&2; exit 1; }
  # K: killed (a test failed, or it ran past the timeout); N: every mutant checked.
  (cd "$work" && PYTHONPATH="$work${MUTMUT_PATH:+:$MUTMUT_PATH}" "$PY" -m mutmut results --all true 2>/dev/null) \
    > "$work/results.txt"
  awk -F': ' -v module="$module" '
    $2 == "killed" || $2 == "timeout" { k++ }
    $2 != "not checked" && $2 != "skipped" && NF == 2 { n++ }
    $2 != "killed" && $2 != "timeout" && $2 != "not checked" && NF == 2 { print }
    END { printf "%s: mutation score: %d/%d\n", module, k, n }' "$work/results.txt"
done
