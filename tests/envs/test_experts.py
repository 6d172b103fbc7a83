"""The scripted experts solve their tasks: a few seeds by default, seeds 0-99 in the slow run."""

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.episode import record_expert_episode, run_expert
from envs.experts.base import FINGERS_SETTLED

TASK_IDS = [task.env_id for task in envs.TASKS.values()]


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_expert_succeeds_on_a_few_seeds(env_id):
    env = gym.make(env_id)
    results = [run_expert(env, seed) for seed in range(3)]
    env.close()
    assert sum(r.success for r in results) >= 2, [r.record() for r in results]
    assert not any(r.sim_unstable for r in results)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", TASK_IDS)
def test_expert_reaches_90_percent_on_seeds_0_to_99(env_id):
    env = gym.make(env_id)
    results = [run_expert(env, seed) for seed in range(100)]
    env.close()
    rate = np.mean([r.success for r in results])
    assert rate >= 0.9, f"{env_id}: expert success {rate:.0%} on seeds 0-99; failed seeds {[r.seed for r in results if not r.success]}"


def test_expert_noise_is_seeded_and_configurable():
    env = gym.make("vtrl/LiftBottle-v1")
    a = run_expert(env, 5, noise=0.2)
    b = run_expert(env, 5, noise=0.2)
    assert a.record() == b.record()
    obs, _ = env.reset(seed=0)
    quiet, loud = envs.make_expert(env, noise=0.0, seed=0), envs.make_expert(env, noise=0.5, seed=0)
    quiet.reset(), loud.reset()
    assert not np.allclose(quiet(obs), loud(obs))
    with pytest.raises(ValueError, match="noise"):
        envs.make_expert(env, noise=-1.0)


def test_make_expert_names_the_known_tasks():
    class Other:
        unwrapped = object()

    with pytest.raises(ValueError, match="no scripted expert for object.*LiftBottle"):
        envs.make_expert(Other())



@pytest.mark.parametrize("task", list(envs.TASKS))
def test_expert_moves_on_when_the_fingers_stop_not_after_a_step_count(task):
    """A wait that runs out a step count while nothing the policy sees moves (the fingers have
    closed on the object, or opened) acts on a hidden counter, which behaviour cloning cannot learn:
    a chunking policy fed the wait's static observation averages the offsets of what follows away
    and never moves on. So after each switch of the gripper command, the expert changes its action
    at the first observation in which the fingers have stopped (``proprio[14]``, the gap velocity)."""
    steps, _ = record_expert_episode(task, 0, {}, 0.0)
    action, gap_velocity = steps["action"], steps["proprio"][:, 14]
    switches = np.flatnonzero(np.diff(np.sign(action[:, 6])) != 0) + 1  # first steps of a new grip command
    late = []
    for start in switches:
        stopped = [t for t in range(start + 2, len(action)) if abs(gap_velocity[t]) < FINGERS_SETTLED]
        if stopped and np.allclose(action[stopped[0]], action[start], atol=0.05):
            late.append((int(start), stopped[0]))
    assert not late, f"{task}: (grip switch, fingers stopped) at {late}: the expert still waits once the fingers stopped"
    if task in ("LiftBottle", "PullOutKey"):
        assert len(switches) > 0, "the demonstration never switches the grip: the test checks nothing"


def _actions_until_touch(env, seed: int, hidden: dict) -> list[np.ndarray]:
    """The noise-free expert's actions from ``reset(seed)`` with ``hidden``, up to the first touch of a pad."""
    expert = envs.make_expert(env, noise=0.0, seed=seed)
    obs, _ = env.reset(seed=seed, options={"hidden": hidden})
    expert.reset()
    actions = []
    while not (obs["tactile_depth_left"].any() or obs["tactile_depth_right"].any()) and len(actions) < 200:
        actions.append(expert(obs))
        obs, *_ = env.step(actions[-1])
    return actions


@pytest.mark.parametrize("task", ["LiftBottle", "PullOutKey"])  # InsertHole, InsertHDMI: the object is in hand at reset
def test_before_touch_the_expert_acts_the_same_whatever_the_hidden_values(task):
    """The experts feel the hidden variables; they do not read them. With the same seed and the hidden
    values at both ends of their ranges, the actions are the same until a pad first touches. (PullOutKey's
    expert reads the key's pose, where the detent's spring shows at 1e-15 before contact: atol 1e-9.)"""
    env = gym.make(envs.TASKS[task].env_id)
    spaces = env.unwrapped.hidden_space.spaces
    for seed in (3, 8):
        low, high = ({k: float(getattr(space, end)) for k, space in spaces.items()} for end in ("low", "high"))
        a, b = _actions_until_touch(env, seed, low), _actions_until_touch(env, seed, high)
        assert len(a) == len(b) >= 10
        np.testing.assert_allclose(np.stack(a), np.stack(b), rtol=0, atol=1e-9)
    env.close()
