"""Counterfactual replays (vtrl.data.counterfactual): the same reset seed and actions under other hidden values
change only the hidden variables and, through touch, what follows contact."""

import numpy as np
import pytest

import envs
from vtrl.data.counterfactual import (BEFORE_CONTACT, counterfactual_replays, record_sequences, replay,
                                      sample_hidden, time_since_contact)


@pytest.fixture(scope="module")
def env():
    env = envs.make_env("LiftBottle", image_size=16, tactile_shape=(8, 8))
    yield env
    env.close()


def test_a_replay_under_the_recorded_hidden_values_is_the_recording(env):
    episode = envs.run_expert(env, seed=3, keep=True)
    hidden, observations = replay(env, 3, np.stack(episode.actions), episode.hidden)
    assert hidden == episode.hidden and len(observations) == len(episode.observations)
    for found, recorded in zip(observations, episode.observations):
        assert all(np.array_equal(found[k], recorded[k]) for k in found)


def test_only_the_hidden_variables_differ_until_contact(env):
    sequences = record_sequences(env, [3])
    replays = list(counterfactual_replays(env, sequences, replays=2, seed=7))
    a, b = replays
    assert [a.hidden, b.hidden] == sample_hidden(env.unwrapped.hidden_space, 2, 7)
    assert all(a.hidden[k] != b.hidden[k] for k in env.unwrapped.hidden_variables)
    assert a.seed == b.seed == 3 and (a.sequence, a.replay, b.replay) == (0, 0, 1)

    first = int(np.flatnonzero(a.since_contact == 0)[0])
    assert first > 0 and first == int(np.flatnonzero(b.since_contact == 0)[0])  # the same approach, the same touch
    for k in a.steps:  # identical at reset
        assert np.array_equal(a.steps[k][0], b.steps[k][0]), k
    for k in [k for k in a.steps if k != "rgb"]:  # touch and proprio identical at every step before contact
        assert np.array_equal(a.steps[k][:first], b.steps[k][:first]), k
    # The camera too, but for the bottle's settling after reset, which its centre of mass shifts by at most one
    # intensity level in a few pixels (LiftBottle v1; the other hidden variables do not show before contact).
    assert np.abs(a.steps["rgb"][:first].astype(int) - b.steps["rgb"][:first]).max() <= 1
    after = slice(first, min(len(a.since_contact), len(b.since_contact)))
    assert not np.array_equal(a.steps["tactile_left"][after], b.steps["tactile_left"][after])
    assert not np.array_equal(a.steps["tactile_depth_left"][after], b.steps["tactile_depth_left"][after])

    touching = [envs.in_contact({k: v[t] for k, v in a.steps.items()}) for t in range(len(a.since_contact))]
    assert touching.index(True) == first and (a.since_contact[:first] == BEFORE_CONTACT).all()
    np.testing.assert_array_equal(a.since_contact[first:], np.arange(len(a.since_contact) - first))


def test_time_since_contact_without_contact():
    blank = {"tactile_depth_left": np.zeros((2, 2)), "tactile_depth_right": np.zeros((2, 2))}
    touch = {"tactile_depth_left": np.zeros((2, 2)), "tactile_depth_right": np.eye(2)}
    assert time_since_contact([blank, blank]).tolist() == [BEFORE_CONTACT, BEFORE_CONTACT]
    assert time_since_contact([blank, touch, blank]).tolist() == [BEFORE_CONTACT, 0, 1]
