"""Every recipe's command line: ``--help`` lists every field of its ``Args``, every preset loads into it,
and the vocabulary is one (``--variant``, ``--seed``, ``--episodes``; ``--device cuda`` refused without a GPU)."""

import dataclasses
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from encoders.presets import CONFIG_DIR, load_preset
from vtrl.training.cli import TorchArgs, parse_args, torch_device

ROOT = Path(__file__).resolve().parents[2]
#: every recipe with its own Args (rl and sb3_baseline are rewritten on another branch)
RECIPES = ("bc", "pretrain", "collect", "evaluate", "compare", "pipeline", "demo", "blind_ceiling", "report",
           "import_episodes")
#: recipe -> the presets that are its Args
PRESETS = {"bc": "bc_*.toml", "pretrain": "pretrain_*.toml", "pipeline": "pipeline_*.toml"}
TRAINERS = ("bc", "pretrain", "pipeline")


#: Runs every recipe as ``python -m recipes.<name> --help`` does (its ``__main__`` block, through runpy), in one
#: interpreter: one start-up and one torch import for all of them. Prints {name: [exit code, stdout, stderr]}.
HELP_ALL = """
import contextlib, io, json, runpy, sys
found = {}
for name in sys.argv[1:]:
    sys.argv = [f"recipes.{name}", "--help"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            runpy.run_module(f"recipes.{name}", run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as exit:
            code = exit.code or 0
    found[name] = [code, out.getvalue(), err.getvalue()]
print(json.dumps(found))
"""


@pytest.fixture(scope="module")
def helps() -> dict:
    env = {**os.environ, "COLUMNS": "200", "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", HELP_ALL, *RECIPES], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("name", RECIPES)
def test_help_lists_every_field_of_its_args(name, helps):
    code, stdout, stderr = helps[name]
    assert code == 0, stderr
    args = importlib.import_module(f"recipes.{name}").Args
    for field in dataclasses.fields(args):
        assert f"--{field.name.replace('_', '-')}" in stdout, f"{name}: --help lacks {field.name}"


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
