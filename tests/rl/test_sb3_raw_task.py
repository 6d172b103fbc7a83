"""SB3 as its users type it: ``PPO("MultiInputPolicy", gym.make("vtrl/..."))`` trains on a raw task's dict
observation with SB3's default extractor (``CombinedExtractor``: NatureCNN on each image, the rest flattened)."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.preprocessing import is_image_space

import envs  # noqa: F401  (registers the vtrl/ tasks)

#: NatureCNN's smallest input side: its 8x8/4, 4x4/2 and 3x3/1 convolutions leave one pixel at 36.
NATURE_CNN_MIN_SIDE = 36


def test_the_default_images_fit_sb3s_default_cnn():
    """The default observation's images (camera, tactile; suite v1's 48 x 36 gel) are big enough for NatureCNN:
    a smaller default would make the one-liner below die with "Kernel size can't be greater than actual
    input size"."""
    images = {k: s.shape for k, s in gym.make("vtrl/LiftBottle-v1").observation_space.spaces.items()
              if is_image_space(s)}
    assert set(images) == {"rgb", "tactile_left", "tactile_right"}
    assert all(min(shape[:2]) >= NATURE_CNN_MIN_SIDE for shape in images.values()), images


@pytest.mark.slow
def test_multi_input_ppo_trains_on_a_raw_task():
    """256 steps (4 rollouts of 64) with SB3's defaults but the rollout and minibatch sizes (~10 s on one core)."""
    env = gym.make("vtrl/LiftBottle-v1")
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    learnt = {k.split(".")[2] for k, v in model.policy.state_dict().items()
              if k.startswith("features_extractor.extractors.") and not torch.equal(before[k], v)}
    assert {"rgb", "tactile_left", "tactile_right"} <= learnt  # every image's CNN was trained
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (7,) and np.all(np.abs(action) <= 1.0)
    env.close()
