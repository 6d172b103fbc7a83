"""Same seed -> same episode, in a fresh env or in one reused after other episodes; different seeds ->
different initial states."""

import gymnasium as gym
import numpy as np
import pytest

import envs

TASK_IDS = [task.env_id for task in envs.TASKS.values()]


def rollout(env_id, seed, steps=15, env=None):
    """Observations and rewards of ``steps`` fixed random actions from ``reset(seed)``, in ``env`` if given
    (left open) or in a fresh env."""
    fresh = env is None
    env = gym.make(env_id) if fresh else env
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
    if fresh:
        env.close()
    return trace, rewards


def assert_same_episode(a, b):
    (trace_a, rewards_a), (trace_b, rewards_b) = a, b
    assert rewards_a == rewards_b and len(trace_a) == len(trace_b)
    for oa, ob in zip(trace_a, trace_b, strict=True):
        assert oa.keys() == ob.keys()
        for key in oa:
            np.testing.assert_array_equal(oa[key], ob[key], err_msg=key)


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_same_seed_same_episode(env_id):
    assert_same_episode(rollout(env_id, seed=7), rollout(env_id, seed=7))


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_a_reused_env_resets_to_the_fresh_env_s_episode(env_id):
    """Tasks change the model at reset (masses, geometry, offsets) and evaluation reuses one env per worker:
    ``reset(seed)`` after other episodes gives the fresh env's episode, dense reward included."""
    env = gym.make(env_id, reward_type="dense")
    for seed in (3, 11):  # other episodes first: other hidden values, other model changes
        rollout(env_id, seed, steps=5, env=env)
    reused = rollout(env_id, seed=7, env=env)
    env.close()
    fresh_env = gym.make(env_id, reward_type="dense")
    assert_same_episode(reused, rollout(env_id, seed=7, env=fresh_env))
    fresh_env.close()


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_different_seeds_different_initial_states(env_id):
    env = gym.make(env_id)
    states = []
    for seed in (0, 1, 2):
        env.reset(seed=seed)
        states.append(np.concatenate([env.unwrapped.data.qpos, env.unwrapped.model.body_pos.ravel()]))
    env.close()
    assert not np.allclose(states[0], states[1]) and not np.allclose(states[1], states[2])
