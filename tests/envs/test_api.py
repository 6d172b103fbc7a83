"""Every task honours the Gymnasium and Stable-Baselines3 contracts; envs/ needs no torch."""

import subprocess
import sys
import warnings

import cv2
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import envs

TASK_IDS = [task.env_id for task in envs.TASKS.values()]


def sb3_check_env(env):
    from stable_baselines3.common.env_checker import check_env

    check_env(env, warn=False)


CHECKER_ALLOWLIST = (
    r".*A Box observation space (minimum|maximum) value is -?infinity",  # proprio: velocities are unbounded
    r"Your observation tactile_depth_(left|right) has an unconventional shape",  # (h, w) maps in mm
    r"It seems that your observation (space )?tactile_shear_(left|right) is an image",  # (h, w, 2) mm fields
)


@pytest.mark.parametrize("checker", [lambda env: gym_check_env(env, skip_render_check=True), sb3_check_env],
                         ids=["gymnasium", "stable-baselines3"])
@pytest.mark.parametrize("env_id", TASK_IDS)
def test_check_env(env_id, checker):
    """The checkers pass with every warning an error, but for advice on the observation's layout that
    does not apply: unbounded ``proprio``, 2-D indentation maps and float shear fields are meant so
    (an SB3 user reads them through a custom extractor)."""
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for allowed in CHECKER_ALLOWLIST:
            warnings.filterwarnings("ignore", message=allowed)
        checker(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_spaces_exposure_and_limits(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_space == gym.spaces.Box(-1, 1, (7,), np.float32)
    assert set(obs) == {"rgb", "tactile_left", "tactile_right", "tactile_depth_left", "tactile_depth_right",
                        "tactile_shear_left", "tactile_shear_right", "proprio"}
    assert obs["rgb"].shape == (64, 64, 3) and obs["tactile_left"].shape == (48, 36, 3)
    assert obs["tactile_depth_left"].shape == (48, 36) and obs["tactile_shear_right"].shape == (48, 36, 2)
    assert "is_success" in info and set(info["hidden"]) == set(env.unwrapped.hidden_space.spaces)
    u = env.unwrapped
    assert u.n_substeps == 25 and u.model.opt.timestep == pytest.approx(0.002)
    assert u.data is not None and u.model is not None
    assert env.spec.max_episode_steps > 0
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert reward in (0.0, 1.0) and isinstance(info["is_success"], bool)
    env.close()


def test_image_sizes_are_configurable():
    env = gym.make("vtrl/LiftBottle-v1", image_size=128, tactile_shape=(24, 40))
    obs, _ = env.reset(seed=0)
    assert obs["rgb"].shape == (128, 128, 3)
    assert obs["tactile_left"].shape == (24, 40, 3) and obs["tactile_depth_right"].shape == (24, 40)
    env.close()


def test_render_frame_shows_camera_and_both_pads():
    env = gym.make("vtrl/LiftBottle-v1", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    np.testing.assert_array_equal(frame, envs.compose_frame(obs))
    env.close()
    # The tactile column: left pad on top, right below, each (48, 36) image shrunk to (32, 24) and centred.
    rng = np.random.default_rng(0)
    left, right = (rng.integers(0, 256, (48, 36, 3), dtype=np.uint8) for _ in range(2))
    frame = envs.compose_frame({**obs, "tactile_left": left, "tactile_right": right})
    np.testing.assert_array_equal(frame[:, :64], obs["rgb"])
    column = frame[:, 64:]
    for rows, image in ((slice(0, 32), left), (slice(32, 64), right)):
        np.testing.assert_array_equal(column[rows, 4:28], cv2.resize(image, (24, 32), interpolation=cv2.INTER_AREA))
        assert not column[rows, :4].any() and not column[rows, 28:].any()  # black margins


def test_bad_config_is_refused_with_the_values():
    with pytest.raises(ValueError, match="physics_dt"):
        envs.EnvConfig(physics_dt=0.004)
    with pytest.raises(ValueError, match="whole number"):
        envs.EnvConfig(control_hz=15.0, physics_dt=0.0015)
    with pytest.raises(ValueError, match="reward_type"):
        envs.EnvConfig(reward_type="shaped")


def test_envs_imports_without_torch():
    code = "import sys, envs, gymnasium as gym; gym.make('vtrl/LiftBottle-v1').reset(seed=0); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
