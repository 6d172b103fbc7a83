"""scripts/gpu_smoke.sh: every stage's command line parses into its recipe's ``Args`` (full and QUICK sizes), and
the full run is what issue 14 asks: pretraining 20 steps, BC 50, residual PPO 2,000 frames, evaluation 4
episodes, all with bf16 autocast on the device. (The QUICK=1 DEVICE=cpu run itself takes minutes: by hand.)"""

import importlib
import os
import shlex
import subprocess
from pathlib import Path

import pytest

from vtrl.training.cli import parse_args

ROOT = Path(__file__).resolve().parents[2]


def commands(tmp_path, **env) -> dict[str, object]:
    """The script's stages as {module: parsed Args}, from its PRINT_ONLY=1 output."""
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "gpu_smoke.sh"), str(tmp_path / "smoke")], check=True,
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PRINT_ONLY": "1", **env})
    parsed = {}
    for line in proc.stdout.splitlines():
        module, *argv = shlex.split(line)
        args = parse_args(importlib.import_module(module).Args, argv)
        parsed[module if module != "recipes.pretrain" else f"{module}{args.stage}"] = args
    assert not (tmp_path / "smoke").exists()  # printed, not run
    return parsed


def test_the_full_run_is_the_issues_and_runs_in_bf16_on_cuda(tmp_path):
    stages = commands(tmp_path)
    assert list(stages) == ["recipes.collect", "recipes.pretrain1", "recipes.pretrain2", "recipes.bc", "recipes.rl",
                            "recipes.evaluate"]
    assert stages["recipes.pretrain1"].steps == stages["recipes.pretrain2"].steps == 20
    assert stages["recipes.bc"].steps == 50 and stages["recipes.rl"].frames == 2000
    assert stages["recipes.evaluate"].episodes == 4
    for name, args in stages.items():
        if name != "recipes.collect":
            assert (args.device, args.amp, args.tf32) == ("cuda", "bf16", True), name
            assert not getattr(args, "compile", False)


@pytest.mark.parametrize("device", ["cpu", "auto"])
def test_the_quick_run_parses_on_any_device_and_compile_reaches_the_trainers(tmp_path, device):
    stages = commands(tmp_path, QUICK="1", DEVICE=device, COMPILE="1", AMP="none")
    assert stages["recipes.bc"].steps == 4 and stages["recipes.rl"].frames == 64
    for name in ("recipes.pretrain1", "recipes.pretrain2", "recipes.bc", "recipes.rl"):
        assert (stages[name].device, stages[name].amp, stages[name].compile) == (device, "none", True), name
    assert stages["recipes.evaluate"].device == device
