"""Evaluation: fixed initial conditions, deterministic results whatever the number of workers."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from torchrl.envs import GymEnv

import envs
from vtrl.bc import save_training_state
from vtrl.evaluation import EVAL_SEED_BASE, evaluate, initial_conditions
from vtrl.run_info import RunInfo

from ..policies.tiny_act import tiny_policy


@pytest.fixture
def policy_dir(tmp_path):
    policy = tiny_policy("act-vision").eval()
    optimizer = policy.make_optimizer()
    run = RunInfo(stage="bc", seed=0, settings={}, task="InsertHDMI", variant="act-vision")
    return save_training_state(tmp_path / "checkpoint", policy, optimizer, run, {"step": 0})


def test_torchrl_reset_with_a_seed_is_the_gymnasium_reset():
    obs, _ = gym.make("vtrl/PullOutKey-v1").reset(seed=7)
    td = GymEnv("vtrl/PullOutKey-v1").reset(seed=7)
    for key in obs:
        np.testing.assert_array_equal(td[key].numpy(), obs[key], err_msg=key)


def test_initial_conditions_are_a_fixed_list():
    assert initial_conditions(3) == [EVAL_SEED_BASE, EVAL_SEED_BASE + 1, EVAL_SEED_BASE + 2]
    assert initial_conditions(2, base=5) == [5, 6]


def test_evaluation_is_deterministic_and_records_every_episode(policy_dir, tmp_path):
    first = evaluate(policy_dir, episodes=2, workers=1, videos=1, video_dir=tmp_path / "videos")
    assert first["task"] == "InsertHDMI" and first["policy"] == "act-vision"
    assert first["seeds"] == initial_conditions(2) == [e["seed"] for e in first["episodes"]]
    assert all(1 <= e["length"] <= envs.TASKS["InsertHDMI"][2] for e in first["episodes"])
    assert (tmp_path / "videos" / first["videos"][0]).stat().st_size > 0
    again = evaluate(policy_dir, episodes=2, workers=1)
    assert again["episodes"] == first["episodes"]


@pytest.mark.slow
def test_two_workers_give_the_same_records(policy_dir):
    one = evaluate(policy_dir, episodes=3, workers=1)
    two = evaluate(policy_dir, episodes=3, workers=2)
    assert one["episodes"] == two["episodes"]


def test_videos_need_a_folder(policy_dir):
    with pytest.raises(ValueError, match="video_dir"):
        evaluate(policy_dir, episodes=1, workers=1, videos=1)


def test_vt_muse_policies_read_the_transform_feature(tmp_path):
    from encoders import Stage2Model, save_model

    from ..encoders.conftest import tiny_config as tiny_encoder_config

    cfg = tiny_encoder_config()  # 16 px camera, 8x8 tactile, 16-d features
    torch.manual_seed(0)
    encoder = save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, 2, tasks=list(envs.TASKS))
    policy = tiny_policy("act-vt-muse", vt_feature_dim=cfg.latent_dim).eval()
    run = RunInfo(stage="bc", seed=0, settings={}, task="InsertHDMI", variant="act-vt-muse", encoder=str(encoder),
                  env={"image_size": cfg.image_size, "tactile_shape": list(cfg.tactile_size)})
    ckpt = save_training_state(tmp_path / "policy", policy, policy.make_optimizer(), run, {"step": 0})
    first = evaluate(ckpt, episodes=1, workers=1)
    assert first["policy"] == "act-vt-muse" and first["episodes"][0]["length"] >= 1
    assert evaluate(ckpt, episodes=1, workers=1)["episodes"] == first["episodes"]
