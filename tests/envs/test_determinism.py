"""Same seed -> same episode; different seeds -> different initial states."""

import gymnasium as gym
import numpy as np
import pytest

import envs

TASK_IDS = [spec[0] for spec in envs.TASKS.values()]


def rollout(env_id, seed, steps=15):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    actions = np.random.default_rng(123).uniform(-1, 1, (steps, 7)).astype(np.float32)
    trace = [obs]
    rewards = []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        trace.append(obs)
        rewards.append(r)
        if terminated or truncated:
            break
    env.close()
    return trace, rewards


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_same_seed_same_episode(env_id):
    a, ra = rollout(env_id, seed=7)
    b, rb = rollout(env_id, seed=7)
    assert ra == rb and len(a) == len(b)
    for oa, ob in zip(a, b):
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key], err_msg=key)


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_different_seeds_different_initial_states(env_id):
    env = gym.make(env_id)
    states = []
    for seed in (0, 1, 2):
        env.reset(seed=seed)
        states.append(np.concatenate([env.unwrapped.data.qpos, env.unwrapped.model.body_pos.ravel()]))
    env.close()
    assert not np.allclose(states[0], states[1]) and not np.allclose(states[1], states[2])
