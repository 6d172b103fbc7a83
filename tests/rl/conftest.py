"""A tiny random-weight encoder and a tiny act-vt-muse BC checkpoint for the residual RL tests."""

import pytest
import torch

import envs
from encoders import Stage2Model, save_model
from vtrl.bc import save_training_state
from vtrl.run_info import RunInfo

from ..encoders.conftest import tiny_config
from ..policies.tiny_act import tiny_policy

TASK = "LiftBottle"


@pytest.fixture(scope="session")
def tiny_encoder(tmp_path_factory) -> str:
    """A Stage II checkpoint: 16 px camera, 8x8 tactile, 16-d features, every task in its list."""
    cfg = tiny_config()
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("rl") / "encoder"
    return str(save_model(folder, Stage2Model(cfg), cfg, 2, tasks=list(envs.TASKS)))


@pytest.fixture(scope="session")
def env_kwargs() -> dict:
    cfg = tiny_config()
    return {"image_size": cfg.image_size, "tactile_shape": list(cfg.tactile_size)}


@pytest.fixture(scope="session")
def bc_dir(tmp_path_factory, tiny_encoder, env_kwargs) -> str:
    """A BC checkpoint folder (act-vt-muse, chunks of 5) as recipes/bc.py writes it."""
    policy = tiny_policy("act-vt-muse", vt_feature_dim=tiny_config().latent_dim).eval()
    run = RunInfo(stage="bc", seed=0, settings={}, task=TASK, variant="act-vt-muse", encoder=tiny_encoder,
                  env=env_kwargs)
    folder = tmp_path_factory.mktemp("rl") / "bc"
    return str(save_training_state(folder, policy, policy.make_optimizer(), run, {"step": 0}))
