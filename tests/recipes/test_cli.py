"""Every recipe's command line: ``--help`` lists every field of its ``Args`` with its help text, every preset loads
into it, and the vocabulary is one (``--variant``, ``--seed``, ``--episodes``; ``--device cuda`` refused without a GPU)."""

import dataclasses
import importlib
import json
import os
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from encoders.presets import CONFIG_DIR, load_preset
from vtrl.training.cli import EvaluationArgs, PPOArgs, TorchArgs, parse_args, torch_device

ROOT = Path(__file__).resolve().parents[2]
#: every recipe with its own Args
RECIPES = ("bc", "pretrain", "collect", "rl", "sb3_baseline", "evaluate", "compare", "pipeline", "demo", "probe",
           "blind_ceiling", "report", "import_episodes", "export")
#: recipe -> the presets that are its Args
PRESETS = {"bc": "bc_*.toml", "pretrain": "pretrain_*.toml", "rl": "rl_*.toml", "sb3_baseline": "sb3_*.toml",
           "pipeline": "pipeline_*.toml"}
BENCHMARKS = sorted(p.stem for p in (ROOT / "benchmarks").glob("*.py"))
TRAINERS = ("bc", "pretrain", "rl", "sb3_baseline", "pipeline")
#: recipes that run policies but log no metrics (they write result files)
EVALUATORS = ("evaluate", "compare")
#: what ``--help`` is run on: the recipes' modules and the benchmarks' scripts
COMMANDS = [f"recipes.{n}" for n in RECIPES] + [f"benchmarks/{n}.py" for n in BENCHMARKS]


#: Runs every recipe as ``python -m recipes.<name> --help`` does, and every benchmark as ``python benchmarks/<name>.py
#: --help`` does (its ``__main__`` block, through runpy), in one interpreter: one start-up and one torch import for
#: all of them. Prints {name: [exit code, stdout, stderr]}.
HELP_ALL = """
import contextlib, io, json, runpy, sys
found = {}
for name in sys.argv[1:]:
    sys.argv = [name, "--help"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            if name.endswith(".py"):
                runpy.run_path(name, run_name="__main__")
            else:
                runpy.run_module(name, run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as exit:
            code = exit.code or 0
    found[name] = [code, out.getvalue(), err.getvalue()]
print(json.dumps(found))
"""


@pytest.fixture(scope="module")
def helps() -> dict:
    env = {**os.environ, "COLUMNS": "200", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", HELP_ALL, *COMMANDS], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def help_texts(stdout: str) -> dict[str, str]:
    """Each flag of a tyro ``--help`` -> the start of its entry after the flag and its metavar: the help text, or
    only "(default: ...)" / "(required)" for a field without a docstring."""
    entries, flag = {}, None
    for line in stdout.splitlines():
        line = line.strip().strip("│").strip()
        found = re.match(r"(?:-h, )?(--[\w.-]+)", line)
        if found:
            flag = found.group(1)
            entries[flag] = (re.split(r"\s{2,}", line, maxsplit=1) + [""])[1]
        elif flag and line and not entries[flag]:
            entries[flag] = line
    return entries


@pytest.mark.slow
@pytest.mark.parametrize("name", COMMANDS)
def test_help_lists_every_field_of_its_args(name, helps):
    code, stdout, stderr = helps[name]
    assert code == 0, stderr
    # a benchmark is a script, not a module of a package
    args = runpy.run_path(str(ROOT / name))["Args"] if name.endswith(".py") else importlib.import_module(name).Args
    texts = help_texts(stdout)
    for field in dataclasses.fields(args):
        flag = field.name.upper() if "Positional" in str(field.type) else f"--{field.name.replace('_', '-')}"
        assert flag in stdout, f"{name}: --help lacks {field.name}"
        assert not re.match(r"\((default|required)", texts.get(flag, "text")), f"{name}: {flag} has no help text"


@pytest.mark.parametrize("name, pattern", PRESETS.items())
def test_every_preset_loads_into_its_recipes_args(name, pattern):
    args = importlib.import_module(f"recipes.{name}").Args
    required = {f.name: "x" for f in dataclasses.fields(args) if f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING}
    paths = sorted(CONFIG_DIR.glob(pattern))
    assert paths
    for path in paths:
        load_preset(args, path, base=required)


def test_the_vocabulary_is_one():
    fields = {name: {f.name for f in dataclasses.fields(importlib.import_module(f"recipes.{name}").Args)}
              for name in RECIPES}
    for name in TRAINERS:
        assert issubclass(importlib.import_module(f"recipes.{name}").Args, TorchArgs), name
        assert {"threads", "device", "logger"} <= fields[name]
    for name in EVALUATORS:
        assert issubclass(importlib.import_module(f"recipes.{name}").Args, EvaluationArgs), name
        assert {"threads", "device", "episodes", "workers"} <= fields[name] and "logger" not in fields[name]
    from recipes import rl, sb3_baseline
    assert issubclass(rl.Args, PPOArgs) and issubclass(sb3_baseline.Args, PPOArgs)  # one set of PPO settings
    assert "variant" in fields["bc"] and "policy" in fields["evaluate"]
    banned = {"seed_start", "seed_base", "seeds", "init"}  # the old names of seed and encoder
    for name, names in fields.items():
        assert not names & banned, (name, names & banned)


def test_bc_flags_override_its_preset():
    from recipes import bc
    args = parse_args(bc.Args, ["--variant", "act-vision", "--task", "T", "--data", "d", "--out", "o",
                                "--grad-clip", "3", "--preset", "bc_paper"])
    assert (args.grad_clip, args.steps, args.act_preset) == (3.0, 20000, "act_paper")


@pytest.mark.skipif(torch.cuda.is_available(), reason="the machine has a GPU")
def test_device_cuda_without_a_gpu_is_a_clear_error():
    with pytest.raises(SystemExit, match="--device cuda: expected a CUDA device, found none.*pass --device cpu"):
        torch_device(TorchArgs(device="cuda"))


@pytest.mark.skipif(torch.cuda.is_available(), reason="the machine has a GPU")
@pytest.mark.parametrize("name", ("rl", "sb3_baseline", "evaluate", "compare"))
def test_every_recipe_refuses_device_cuda_without_a_gpu_before_it_starts(name, tmp_path):
    recipe = importlib.import_module(f"recipes.{name}")
    values = {"frames": 8, "tasks": ["LiftBottle"]}  # the other required fields: paths that do not exist
    required = {f.name: values.get(f.name, str(tmp_path / "none")) for f in dataclasses.fields(recipe.Args)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    with pytest.raises(SystemExit, match="--device cuda: expected a CUDA device, found none"):
        recipe.main(recipe.Args(**required, device="cuda"))


@pytest.mark.slow  # a fresh interpreter importing torch and torchrl
def test_a_recipe_that_imports_torchrl_first_still_renders_with_the_gl_backend_envs_chooses():
    # python -m recipes.rl on a headless machine: torchrl imports mujoco, which fixes its GL backend at import;
    # before envs had set MUJOCO_GL, that was GLFW, and the first rendered frame failed without a display.
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"} | {"OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    check = "import recipes.rl, mujoco, os; print(mujoco.GLContext.__module__, os.environ['MUJOCO_GL'])"
    proc = subprocess.run([sys.executable, "-c", check], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    backend, chosen = proc.stdout.split()  # chosen: envs' default (egl)
    assert backend == f"mujoco.{chosen}"
