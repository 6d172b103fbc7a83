"""The behaviour-cloning recipe on a tiny synthetic dataset: every variant, resume, bad inputs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from encoders import Stage2Model, VTMuseConfig, save_checkpoint
from vtrl.bc import normalization_stats, read_run
from vtrl.data import build_dataset, open_dataset, write_episode
from vtrl.policies import ACTPolicy

from ..data.conftest import make_steps

ROOT = Path(__file__).resolve().parents[2]
TINY_ACT = """
chunk_size = 4
n_action_steps = 4
d_model = 32
n_heads = 2
dim_feedforward = 64
n_vae_encoder_layers = 1
backbone_channels = [8, 16]
backbone_groups = 4
n_memory_tokens = 2
vt_feature_dim = 16
"""
TINY_BC = """
policy = "{act}"
steps = {steps}
batch_size = 4
ckpt_every = 2
log_every = 2
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("bc")
    files = [write_episode(root / f"e{i}.npz", make_steps(10, seed=i, image=16, tactile=8), task, i)
             for i, task in enumerate(["InsertHole", "LiftBottle"] * 3)]
    data = build_dataset(files, root / "data", ["LiftBottle", "InsertHole"], bc_per_task=2, heldout_per_task=0)
    (root / "act.toml").write_text(TINY_ACT)
    cfg = VTMuseConfig(image_size=16, tactile_size=(8, 8), tactile_image_size=16, patch_size=8, vit_dim=16, vit_depth=2,
                       trainable_blocks=2, vit_heads=2, token_dim=16, num_heads=2, memory_depth=1, latent_depth=1,
                       latent_dim=16, decoder_channels=4)
    torch.manual_seed(0)
    encoder = save_checkpoint(root / "encoder", Stage2Model(cfg), cfg, 2, extra={"tasks": ["LiftBottle", "InsertHole"]})
    return root, data, encoder


def bc_preset(root, steps):
    path = root / f"bc_{steps}.toml"
    path.write_text(TINY_BC.format(act=root / "act.toml", steps=steps))
    return path


def bc(*args):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "recipes.bc", "--threads", "1", *args], cwd=ROOT, env=env,
                          check=True, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("variant", ["act-vision", "act-visuotactile", "act-vt-muse"])
def test_every_variant_trains_and_stores_its_statistics(setup, tmp_path, variant):
    root, data, encoder = setup
    extra = ["--encoder", str(encoder)] if variant == "act-vt-muse" else []
    bc("--policy", variant, "--task", "InsertHole", "--data", str(data), "--out", str(tmp_path), "--preset", str(bc_preset(root, 2)), *extra)
    policy = ACTPolicy.from_pretrained(tmp_path / "checkpoint")
    assert policy.config.variant == variant and policy.config.chunk_size == 4
    ds = open_dataset(data)
    stats = normalization_stats(ds, ds.rows("InsertHole", "bc"))
    torch.testing.assert_close(policy.action_normalizer.mean, stats["action"]["mean"])
    run = read_run(tmp_path / "checkpoint")
    assert run["task"] == "InsertHole" and run["bc_episodes"] == 2 and (run["encoder"] is not None) == (variant == "act-vt-muse")
    assert list((tmp_path / "logs").rglob("l1_loss.csv"))


def test_a_rerun_resumes_from_the_checkpoint(setup, tmp_path):
    root, data, _ = setup
    args = ["--policy", "act-vision", "--task", "LiftBottle", "--data", str(data), "--out", str(tmp_path)]
    bc(*args, "--preset", str(bc_preset(root, 2)))
    bc(*args, "--preset", str(bc_preset(root, 4)))
    assert json.loads((tmp_path / "run.json").read_text())["resumed_at"] == 2
    assert json.loads((tmp_path / "checkpoint" / "trainer.json").read_text())["step"] == 4


@pytest.mark.parametrize("extra, message", [(["--policy", "act-vt-muse"], "--encoder is required"),
                                            (["--policy", "act-vision", "--encoder", "x"], "only for act-vt-muse")])
def test_encoder_flag_must_match_the_variant(setup, tmp_path, extra, message):
    root, data, _ = setup
    with pytest.raises(subprocess.CalledProcessError) as err:
        bc("--task", "LiftBottle", "--data", str(data), "--out", str(tmp_path), "--preset", str(bc_preset(root, 2)), *extra)
    assert message in err.value.stderr


def test_an_encoder_of_other_tasks_is_refused(setup, tmp_path):
    root, data, _ = setup
    cfg = VTMuseConfig(image_size=16, tactile_size=(8, 8), tactile_image_size=16, patch_size=8, vit_dim=16, vit_depth=2,
                       trainable_blocks=2, vit_heads=2, token_dim=16, num_heads=2, memory_depth=1, latent_depth=1,
                       latent_dim=16, decoder_channels=4)
    other = save_checkpoint(tmp_path / "enc", Stage2Model(cfg), cfg, 2, extra={"tasks": ["PullOutKey"]})
    with pytest.raises(subprocess.CalledProcessError) as err:
        bc("--policy", "act-vt-muse", "--task", "LiftBottle", "--data", str(data), "--out", str(tmp_path / "o"),
           "--preset", str(bc_preset(root, 2)), "--encoder", str(other))
    assert "is not in the task list" in err.value.stderr
