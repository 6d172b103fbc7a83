"""Bad actions are refused before they touch the simulation; divergence ends the episode cleanly."""

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401


@pytest.fixture
def env():
    env = gym.make("vtrl/LiftBottle-v1")
    env.reset(seed=0)
    yield env
    env.close()


@pytest.mark.parametrize(
    "action, message",
    [
        (np.full(7, np.nan), "finite"),
        (np.array([0, 0, np.inf, 0, 0, 0, 0]), "finite"),
        (np.zeros(6), r"shape \(7,\)"),
        (np.zeros((1, 7)), r"shape \(7,\)"),
    ],
)
def test_bad_action_raises_and_leaves_state_untouched(env, action, message):
    data = env.unwrapped.data
    before = (data.qpos.copy(), data.qvel.copy(), data.time, data.mocap_pos.copy())
    with pytest.raises(ValueError, match=message):
        env.step(action)
    np.testing.assert_array_equal(data.qpos, before[0])
    np.testing.assert_array_equal(data.qvel, before[1])
    np.testing.assert_array_equal(data.mocap_pos, before[3])
    assert data.time == before[2]
    env.step(np.zeros(7, np.float32))  # and the env is still usable


def test_out_of_range_actions_are_clipped(env):
    u = env.unwrapped
    start = u.hand_pos.copy()
    env.step(np.array([50, 0, 0, 0, 0, 0, 0], np.float32))
    assert u.data.mocap_pos[0][0] - start[0] == pytest.approx(u.config.max_translation, abs=1e-9)


def test_divergence_truncates_with_a_flag_and_requires_reset(env):
    u = env.unwrapped
    u.data.qvel[:] = 1e12  # what a blown-up simulation looks like
    obs, reward, terminated, truncated, info = env.step(np.zeros(7, np.float32))
    assert truncated and not terminated and info["sim_unstable"] and reward == 0.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7, np.float32))
    obs, _ = env.reset(seed=1)
    obs, *_ , info = env.step(np.zeros(7, np.float32))
    assert not info["sim_unstable"]


def test_step_before_reset_raises():
    env = gym.make("vtrl/LiftBottle-v1")
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(7, np.float32))
