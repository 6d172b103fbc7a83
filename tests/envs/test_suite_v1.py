"""The suite-v1 contract every task meets: hidden variables as data, a counterfactual in which only
the hidden variable changes, and experts that get touch only through the observation."""

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.rotations import quat_error

TASKS = list(envs.TASKS)


def make(task, **kw):
    return gym.make(envs.TASKS[task].env_id, **kw)


def extremes(env, end):
    """Every hidden variable at its low (end=0) or high (end=1) bound."""
    space = env.unwrapped.hidden_space
    return {k: float(space[k].low if end == 0 else space[k].high) for k in space.spaces}


@pytest.mark.parametrize("task", TASKS)
def test_hidden_variables_are_data(task):
    env = make(task)
    space = env.unwrapped.hidden_space
    assert isinstance(space, gym.spaces.Dict) and len(space) >= 1
    _, info = env.reset(seed=3)
    assert set(info["hidden"]) == set(space.spaces)
    assert all(space[k].contains(np.asarray(v, space[k].dtype)) for k, v in info["hidden"].items())
    assert info["hidden"] == env.unwrapped.hidden
    assert not set(space.spaces) & set(env.observation_space.spaces), "hidden variables must never be observations"
    # Overrides set exactly the requested values and leave the other draws as they were.
    key = next(iter(space.spaces))
    value = float(space[key].low)
    _, again = env.reset(seed=3, options={"hidden": {key: value}})
    assert again["hidden"][key] == value
    assert {k: v for k, v in again["hidden"].items() if k != key} == {k: v for k, v in info["hidden"].items() if k != key}
    visible = {k: v for k, v in env.unwrapped.sample.items() if k not in space.spaces}
    env.reset(seed=3)
    assert visible == {k: v for k, v in env.unwrapped.sample.items() if k not in space.spaces}


@pytest.mark.parametrize("task", TASKS)
def test_bad_hidden_values_and_ranges_are_refused(task):
    env = make(task)
    space = env.unwrapped.hidden_space
    key = next(iter(space.spaces))
    with pytest.raises(ValueError, match="unknown hidden variables"):
        env.reset(seed=0, options={"hidden": {"no_such_variable": 0.0}})
    with pytest.raises(ValueError, match=f"hidden variable '{key}' must lie in"):
        env.reset(seed=0, options={"hidden": {key: float(space[key].high) + 1.0}})
    with pytest.raises(ValueError, match="must be a number"):
        env.reset(seed=0, options={"hidden": {key: "high"}})
    with pytest.raises(ValueError, match="at most the key 'hidden'"):
        env.reset(seed=0, options={"hiddne": {}})
    with pytest.raises(ValueError, match="unknown config.extra keys"):
        make(task, extra={"no_such_range": (0.0, 1.0)})
    with pytest.raises(ValueError, match=r"\(low, high\) pair"):
        make(task, extra={key: 3.0})
    with pytest.raises(ValueError, match="low <= high"):
        make(task, extra={key: (1.0, 0.0)})
    # A range given through config.extra is the hidden space's range.
    lo, hi = env.unwrapped.ranges[key]
    narrow = make(task, extra={key: (lo, (lo + hi) / 2)})
    assert float(narrow.unwrapped.hidden_space[key].high) == (lo + hi) / 2


def replay(env, seed, hidden, actions):
    obs, _ = env.reset(seed=seed, options={"hidden": hidden})
    frames = [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        frames.append(obs)
        if terminated or truncated:
            break
    return frames


def touched(obs):
    return obs["tactile_depth_left"].any() or obs["tactile_depth_right"].any()


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_counterfactual_only_touch_tells_the_hidden_variable(task):
    """Same seed, same actions, the two extremes of the hidden variables: the camera sees the same
    scene at reset, the hand follows the same path (the arm is position-controlled), and touch differs."""
    env = make(task, tactile_noise_std=0.0)
    low, high = extremes(env, 0), extremes(env, 1)
    seed = 11
    obs, _ = env.reset(seed=seed, options={"hidden": low})
    expert = envs.make_expert(env, noise=0.1, seed=seed)
    expert.reset()
    actions = []
    for _ in range(env.spec.max_episode_steps):
        actions.append(expert(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        if terminated or truncated:
            break
    a = replay(env, seed, low, actions)
    b = replay(make(task, tactile_noise_std=0.0), seed, high, actions)
    np.testing.assert_array_equal(a[0]["rgb"], b[0]["rgb"], err_msg="the hidden variable changed the camera image at reset")
    n = min(len(a), len(b))
    for t in range(n):
        pa, pb = a[t]["proprio"], b[t]["proprio"]
        dist = np.linalg.norm(pa[:3] - pb[:3])
        angle = np.degrees(np.linalg.norm(quat_error(pa[3:7].astype(np.float64), pb[3:7].astype(np.float64))))
        assert dist < 0.002, f"step {t}: hand positions {dist * 1000:.2f} mm apart (limit 2 mm)"
        assert angle < 1.0, f"step {t}: hand orientations {angle:.2f} deg apart (limit 1 deg)"
    contact = next((t for t in range(n) if touched(a[t]) or touched(b[t])), None)
    assert contact is not None, "the expert's actions never made contact"
    keys = [k for k in a[0] if k.startswith("tactile_")]
    differs = [t for t in range(contact, n) if any(not np.array_equal(a[t][k], b[t][k]) for k in keys)]
    assert differs, "touch is the same under both extremes of the hidden variable"


def test_blank_touch_is_what_a_sensor_without_contact_reports():
    env = make("LiftBottle", tactile_noise_std=0.0)
    obs, _ = env.reset(seed=0)
    assert not touched(obs)
    blank = envs.blank_touch(obs)
    assert set(blank) == set(obs)
    for key in obs:
        np.testing.assert_array_equal(blank[key], obs[key], err_msg=key)  # no contact at reset: nothing to blank
    pressed = {k: (v + 1 if k.startswith("tactile_") else v) for k, v in obs.items()}
    blank = envs.blank_touch(pressed)
    for key in obs:
        np.testing.assert_array_equal(blank[key], obs[key], err_msg=key)
        assert blank[key].dtype == obs[key].dtype and blank[key].shape == obs[key].shape


def success_rate(task, seeds, touch=True, blank=False):
    env = make(task)
    wins = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        expert = envs.make_expert(env, noise=0.1, seed=seed, touch=touch)
        expert.reset()
        while True:
            obs, _, terminated, truncated, _ = env.step(expert(envs.blank_touch(obs) if blank else obs))
            if terminated or truncated:
                wins += bool(terminated)
                break
    return wins / len(seeds)


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_experts_feel_only_through_the_observation(task):
    """Fed blank touch, the full expert falls to the touch-blind variant (within 10 points); with
    touch it does far better. (The 100-seed figures are in each task's docstring:
    ``python -m recipes.blind_ceiling``.)"""
    seeds = range(20)
    full = success_rate(task, seeds)
    blind = success_rate(task, seeds, touch=False)
    fed_blank = success_rate(task, seeds, blank=True)
    assert abs(fed_blank - blind) <= 0.10 + 1e-9, f"{task}: fed blank touch {fed_blank:.0%}, touch-blind {blind:.0%}"
    assert full >= 0.85 and blind <= 0.45, f"{task}: full {full:.0%}, blind {blind:.0%} on seeds 0-19"
