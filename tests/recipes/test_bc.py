"""The behaviour-cloning recipe on a tiny synthetic dataset: every variant, resume, bad inputs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from encoders import Stage2Model, VTMuseConfig, load_encoder, read_checkpoint, save_model, write_checkpoint
from vtrl.bc import normalization_stats, vt_features
from vtrl.data import build_dataset, open_dataset, write_episode
from vtrl.policies import ACTPolicy
from vtrl.run_info import RunInfo
from vtrl.transforms import encoder_task_id

from ..data.conftest import make_steps
from ..encoders.conftest import assert_same_state
from ..vtrl.test_logging import read_tensorboard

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
act_preset = "{act}"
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
    data = build_dataset(files, root / "data", ["LiftBottle", "InsertHole"], bc_per_task=2, heldout_per_task=1)
    (root / "act.toml").write_text(TINY_ACT)
    cfg = VTMuseConfig(image_size=16, tactile_size=(8, 8), tactile_image_size=16, patch_size=8, vit_dim=16, vit_depth=2,
                       trainable_blocks=2, vit_heads=2, token_dim=16, num_heads=2, memory_depth=1, latent_depth=1,
                       latent_dim=16, decoder_channels=4)
    torch.manual_seed(0)
    encoder = save_model(root / "enc" / "checkpoint", Stage2Model(cfg), cfg, 2, tasks=["LiftBottle", "InsertHole"])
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
    extra = ["--encoder", str(encoder.parent)] if variant == "act-vt-muse" else []  # the pretraining run folder
    bc("--variant", variant, "--task", "InsertHole", "--data", str(data), "--out", str(tmp_path), "--preset", str(bc_preset(root, 2)), *extra)
    policy = ACTPolicy.from_pretrained(tmp_path / "checkpoint")
    assert policy.config.variant == variant and policy.config.chunk_size == 4
    ds = open_dataset(data)
    rows = ds.rows("InsertHole", "bc")
    task_id = encoder_task_id(str(encoder), "InsertHole")
    features = vt_features(ds, rows, load_encoder(encoder), task_id) if variant == "act-vt-muse" else None
    stats = normalization_stats(ds, rows, tuple(policy.normalized_keys), vt_feature=features)
    assert set(stats) == set(policy.config.observation_keys) | {"action"}  # every input is standardised
    for key, values in stats.items():
        torch.testing.assert_close(policy.normalizer(key).mean.flatten(), values["mean"])
        torch.testing.assert_close(policy.normalizer(key).std.flatten(), values["std"].clamp_min(1e-3))
    run = RunInfo.read(tmp_path / "checkpoint")
    assert run == RunInfo.read(tmp_path) and run.stage == "bc" and run.variant == variant and run.method == variant
    assert run.task == "InsertHole" and run.derived["bc_episodes"] == 2 and run.env == {"image_size": 16,
                                                                                       "tactile_shape": [8, 8]}
    assert run.encoder == (str(encoder.resolve()) if variant == "act-vt-muse" else None)
    assert list((tmp_path / "logs").rglob("train/l1_loss.csv"))
    (val,) = (tmp_path / "logs").rglob("val/l1_loss.csv")  # the held-out episode, at the last step
    step, value = val.read_text().split()[-1].split(",")
    assert int(step) == 2 and float(value) > 0.0


def test_logger_tensorboard_writes_the_same_scalars(setup, tmp_path):
    root, data, _ = setup
    bc("--variant", "act-vision", "--task", "InsertHole", "--data", str(data), "--out", str(tmp_path),
       "--preset", str(bc_preset(root, 2)), "--logger", "tensorboard")
    scalars = read_tensorboard(tmp_path / "logs", "bc_act-vision")
    assert {"train/l1_loss", "train/grad_norm", "val/l1_loss"} <= set(scalars)
    assert [step for step, _ in scalars["val/l1_loss"]] == [2] and scalars["val/l1_loss"][0][1] > 0.0
    assert not list((tmp_path / "logs").rglob("*.csv"))


def test_image_statistics_are_per_channel_in_unit_range(setup):
    """Per-channel image statistics equal those of the frames in [0, 1], computed at once."""
    _, data, _ = setup
    ds = open_dataset(data)
    rows = ds.rows("LiftBottle", "bc")
    stats = normalization_stats(ds, rows, ("rgb", "proprio"))
    pixels = torch.as_tensor(ds.td["rgb"][rows]).reshape(-1, 3).double() / 255  # (N * H * W, 3)
    torch.testing.assert_close(stats["rgb"]["mean"], pixels.mean(0).float())
    torch.testing.assert_close(stats["rgb"]["std"], pixels.std(0, unbiased=False).float())
    with pytest.raises(ValueError, match="vt_features"):
        normalization_stats(ds, rows, ("vt_feature",))


def test_a_checkpoint_without_statistics_is_refused_clearly(setup, tmp_path):
    """A policy saved before vt_feature and the images were standardised names what is missing and the fix."""
    root, data, encoder = setup
    bc("--variant", "act-vt-muse", "--task", "InsertHole", "--data", str(data), "--out", str(tmp_path),
       "--preset", str(bc_preset(root, 2)), "--encoder", str(encoder))
    ckpt = read_checkpoint(tmp_path / "checkpoint", "act")
    tensors = {k: v for k, v in ckpt.tensors.items() if not k.startswith(("vt_feature_", "rgb_", "tactile_"))}
    write_checkpoint(ckpt.path, "act", ckpt.config, tensors)
    with pytest.raises(ValueError, match=r"no normalisation statistics for \['rgb', 'tactile_left', 'tactile_right', "
                                         r"'vt_feature'\].*retrain the policy with recipes/bc.py"):
        ACTPolicy.from_pretrained(tmp_path / "checkpoint")


def test_a_rerun_resumes_from_the_checkpoint(setup, tmp_path):
    """2 steps, then the same command with 4, equal a straight 4-step run bit for bit: weights, optimiser state,
    sampler and RNG states (the files' sha256 in config.json; run.json differs by resumed_at and its date)."""
    root, data, _ = setup
    args = ["--variant", "act-vision", "--task", "LiftBottle", "--data", str(data)]
    bc(*args, "--out", str(tmp_path / "resumed"), "--preset", str(bc_preset(root, 2)))
    bc(*args, "--out", str(tmp_path / "resumed"), "--preset", str(bc_preset(root, 4)))
    bc(*args, "--out", str(tmp_path / "straight"), "--preset", str(bc_preset(root, 4)))
    assert RunInfo.read(tmp_path / "resumed").resumed_at == 2 and RunInfo.read(tmp_path / "straight").resumed_at == 0
    resumed, straight = (json.loads((tmp_path / out / "checkpoint" / "config.json").read_text())["files"]
                         for out in ("resumed", "straight"))
    assert set(resumed) == set(straight) and "optimizer.safetensors" in resumed
    weights = [read_checkpoint(tmp_path / out / "checkpoint", "act").tensors for out in ("resumed", "straight")]
    assert_same_state(*weights)  # names the tensor that differs
    assert {k: v for k, v in resumed.items() if k != "run.json"} == {k: v for k, v in straight.items() if k != "run.json"}
    assert json.loads((tmp_path / "resumed" / "checkpoint" / "trainer.json").read_text())["step"] == 4


@pytest.mark.parametrize("extra, message", [(["--variant", "act-vt-muse"], "--encoder is required"),
                                            (["--variant", "act-vision", "--encoder", "x"], "only for act-vt-muse")])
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
    other = save_model(tmp_path / "enc", Stage2Model(cfg), cfg, 2, tasks=["PullOutKey"])
    with pytest.raises(subprocess.CalledProcessError) as err:
        bc("--variant", "act-vt-muse", "--task", "LiftBottle", "--data", str(data), "--out", str(tmp_path / "o"),
           "--preset", str(bc_preset(root, 2)), "--encoder", str(other))
    assert "is not in the task list" in err.value.stderr
