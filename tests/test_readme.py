"""The README's "Bring your own" snippets run as written: each in a fresh interpreter, in a folder holding what
it names (a robomimic file, a task module, an encoder checkpoint), and each prints what it promises."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from encoders import Stage2Model, save_model
from tests.data.test_robomimic import write_robomimic
from tests.encoders.conftest import TINY

ROOT = Path(__file__).resolve().parents[1]


def snippet(name: str) -> str:
    """The python block after ``<!-- snippet: name -->`` in the README."""
    found = re.search(rf"<!-- snippet: {name} -->\n```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert found, f"README.md has no python block after <!-- snippet: {name} -->"
    return found.group(1)


def run(code: str, cwd: Path) -> str:
    assert len(code.strip().splitlines()) <= 5, code  # the README promises five lines
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": f"{cwd}:{ROOT}", "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_own_robot_data(tmp_path):
    write_robomimic(tmp_path / "demos.hdf5", {n: 3 + n for n in range(6)})
    out = run(snippet("data"), tmp_path)
    assert out.startswith("['Lift'] {") and "'rgb_wrist': [6, 6, 3]" in out and "'proprio': [9]" in out
    assert (tmp_path / "data" / "mine" / "meta.json").is_file()


def test_own_task(tmp_path):
    shutil.copy(ROOT / "tests" / "envs" / "custom_task.py", tmp_path / "mytask.py")
    out = run(snippet("task"), tmp_path)
    keys, success = out.strip().rsplit(" ", 1)
    assert "'rgb'" in keys and "'tactile_left'" in keys and success == "False"


@pytest.mark.slow
def test_the_encoder_in_a_torchrl_pipeline(tmp_path):
    from encoders import VTMuseConfig

    cfg = VTMuseConfig(**{**TINY, "image_size": 64, "tactile_size": (48, 36)})  # the env's default sizes
    torch.manual_seed(0)
    save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, stage=2, tasks=["LiftBottle"])
    out = run(snippet("encoder"), tmp_path)
    assert out.strip() == f"torch.Size([3, {cfg.latent_dim}])"
