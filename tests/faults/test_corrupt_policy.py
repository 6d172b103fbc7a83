"""Fault: 16 bytes flipped in the middle of a saved policy's weights (the file keeps its size and parses as
safetensors: only the hash catches it). Every policy kind refuses to load, naming the file: a BC checkpoint, an
RL policy (its agent and its BC base), an SB3 policy; ``recipes.evaluate`` exits non-zero and writes nothing."""

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from stable_baselines3.common.policies import ActorCriticPolicy

from encoders import read_checkpoint
from envs import PROPRIO_DIM
from vtrl.bc import save_training_state
from vtrl.evaluation import load_policy
from vtrl.rl.residual import ResidualAgent, ResidualPolicy
from vtrl.rl.sb3_policy import SB3Policy, sb3_policy_kwargs
from vtrl.run_info import RunInfo

from ..policies.tiny_act import tiny_policy

ROOT = Path(__file__).resolve().parents[2]


def flip_16_bytes(file: Path) -> None:
    raw = bytearray(file.read_bytes())
    middle = len(raw) // 2
    raw[middle:middle + 16] = bytes(b ^ 0xFF for b in raw[middle:middle + 16])
    file.write_bytes(bytes(raw))


def bc_policy(folder: Path) -> Path:
    policy = tiny_policy("act-vision").eval()
    run = RunInfo(stage="bc", seed=0, settings={}, task="InsertHDMI", variant="act-vision")
    ckpt = save_training_state(folder / "checkpoint", policy, policy.make_optimizer(), run, {"step": 0})
    run.write(folder)
    return ckpt


def residual_policy(folder: Path) -> Path:
    base = tiny_policy("act-vt-muse", vt_feature_dim=16).eval()
    return ResidualPolicy(base, ResidualAgent.for_base(base, vt_feature_dim=16)).save_pretrained(folder / "policy")


def sb3_policy(folder: Path) -> Path:
    kwargs = {"net_arch": [8], "activation_fn": "Tanh"}
    space = gym.spaces.Box(-np.inf, np.inf, shape=(16 + PROPRIO_DIM,), dtype=np.float32)
    actions = gym.spaces.Box(-1.0, 1.0, shape=(7,), dtype=np.float32)
    network = ActorCriticPolicy(space, actions, lambda _: 0.0, **sb3_policy_kwargs(kwargs))
    return SB3Policy(network, ("vt_feature", "proprio"), (16, PROPRIO_DIM), kwargs).save_pretrained(folder / "policy")


@pytest.mark.parametrize("make, file", [(bc_policy, "model.safetensors"), (residual_policy, "model.safetensors"),
                                        (residual_policy, "base/model.safetensors"), (sb3_policy, "model.safetensors")],
                         ids=["bc", "rl-agent", "rl-base", "sb3"])
def test_flipped_weights_are_refused(tmp_path, make, file):
    folder = make(tmp_path)
    load_policy(folder)  # whole, it loads
    flip_16_bytes(folder / file)
    with pytest.raises(ValueError, match=rf"checkpoint file {folder / file} is corrupted or truncated: sha256 expected "
                                         rf"[0-9a-f]{{16}}\.\.\., found [0-9a-f]{{16}}\.\.\.; use another checkpoint"):
        load_policy(folder)


def test_evaluate_refuses_flipped_bc_weights(tmp_path):
    """The fault as found: ``recipes.evaluate --policy`` on a BC run folder whose weights were flipped."""
    flip_16_bytes(bc_policy(tmp_path / "bc") / "model.safetensors")
    out = tmp_path / "eval.json"
    result = subprocess.run([sys.executable, "-m", "recipes.evaluate", "--policy", str(tmp_path / "bc"), "--episodes",
                             "1", "--workers", "1", "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode != 0 and not out.exists()
    assert "model.safetensors is corrupted or truncated" in result.stderr.strip().splitlines()[-1]


def test_the_flip_is_in_the_weights_not_the_header(tmp_path):
    """What the hash alone catches: the flipped file still parses, with one tensor changed."""
    folder = bc_policy(tmp_path)
    before = {k: v.clone() for k, v in read_checkpoint(folder, "act").tensors.items()}
    flip_16_bytes(folder / "model.safetensors")
    after = load_file(str(folder / "model.safetensors"))
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    assert set(after) == set(before) and len(changed) == 1
