"""The one episode loop and the one env factory: same seed and actions give the same episode, bit for bit."""

import numpy as np
import pytest

import envs
from envs.episode import OBS_KEYS, record_expert_episode


class SeededActions:
    """Random actions from a generator seeded again at every episode start (``reset``)."""

    def __init__(self, seed: int):
        self.seed, self.rng = seed, None

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, obs) -> np.ndarray:
        return self.rng.uniform(-1, 1, 7).astype(np.float32)


def test_same_seed_and_actions_give_the_same_episode():
    env = envs.make_env("PullOutKey", max_episode_steps=15)
    act = SeededActions(3)
    a = envs.run_episode(env, act, seed=7, reset=act.reset, keep=True)
    b = envs.run_episode(envs.make_env("PullOutKey", max_episode_steps=15), act, seed=7, reset=act.reset, keep=True)
    assert a.record() == b.record() and a.hidden == b.hidden
    assert a.length == 15 and len(a.observations) == 16 and len(a.actions) == len(a.successes) == 15
    for obs_a, obs_b in zip(a.observations, b.observations, strict=True):
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key], err_msg=key)
    np.testing.assert_array_equal(np.stack(a.actions), np.stack(b.actions))
    other = envs.run_episode(env, act, seed=8, reset=act.reset)
    assert other.hidden != a.hidden and not other.observations  # another initial condition; nothing kept
    assert not a.success and a.ret == 0.0 and not a.sim_unstable  # random actions, truncated at 15 steps


def test_max_steps_ends_the_episode_after_that_many_actions():
    act = SeededActions(3)
    full = envs.run_episode(envs.make_env("PullOutKey", max_episode_steps=15), act, seed=7, reset=act.reset, keep=True)
    cut = envs.run_episode(envs.make_env("PullOutKey"), act, seed=7, reset=act.reset, keep=True, max_steps=4)
    assert cut.length == 4 and len(cut.observations) == 5 and cut.success == full.successes[3]
    for obs_cut, obs_full in zip(cut.observations, full.observations[:5], strict=True):
        np.testing.assert_array_equal(obs_cut["tactile_depth_left"], obs_full["tactile_depth_left"])
        np.testing.assert_array_equal(obs_cut["proprio"], obs_full["proprio"])


def test_the_recorded_expert_episode_is_the_loop_s_trajectory():
    steps, hidden = record_expert_episode("LiftBottle", 2, {"image_size": 32}, 0.1)
    episode = envs.run_expert(envs.make_env("LiftBottle", image_size=32), 2, keep=True)
    assert hidden == episode.hidden and len(steps["action"]) == episode.length
    for key in OBS_KEYS:
        np.testing.assert_array_equal(steps[key], np.stack([o[key] for o in episode.observations[:-1]]), err_msg=key)
    np.testing.assert_array_equal(steps["action"], np.stack(episode.labels))
    assert steps["success"].tolist() == episode.successes and steps["success"][-1] == episode.success


def test_demonstrations_record_the_expert_s_action_before_its_noise():
    """DART: the noisy action is executed, the expert's own choice is the label. The two differ by
    the noise on the six motion dimensions (where no clip cut it) and never on the gripper."""
    env = envs.make_env("LiftBottle", image_size=32)
    noisy = envs.run_expert(env, 3, noise=0.1, keep=True)
    executed, labels = np.stack(noisy.actions), np.stack(noisy.labels)
    assert labels.shape == executed.shape == (noisy.length, 7)
    np.testing.assert_array_equal(executed[:, 6], labels[:, 6])
    free = np.abs(executed[:, :6]) < 1.0  # not clipped
    residual = (executed[:, :6] - labels[:, :6])[free]
    assert 0.08 < residual.std() < 0.12 and abs(residual.mean()) < 0.02  # the expert's N(0, 0.1)
    clean = envs.run_expert(env, 3, noise=0.0, keep=True)
    np.testing.assert_array_equal(np.stack(clean.actions), np.stack(clean.labels))
    assert envs.run_expert(env, 3, noise=0.1).labels == []  # kept only with keep


def test_make_env_names_the_tasks():
    assert envs.make_env("InsertHole", image_size=32).unwrapped.config.image_size == 32
    with pytest.raises(ValueError,
                       match=r"unknown task 'Stack': expected a registered task \(\['InsertHDMI'.*register_task"):
        envs.make_env("Stack")
