"""Counterfactual probe data: fixed action sequences replayed under sampled hidden values.

    sequences = record_sequences(env, seeds=[0, 1, 2])                # the scripted expert's executed actions
    for replay in counterfactual_replays(env, sequences, replays=4, seed=0):
        replay.steps["rgb"], replay.hidden, replay.since_contact         # (T + 1, ...), {name: value}, (T + 1,)

A sequence is the expert's executed actions from ``reset(seed=s)`` (``envs.run_expert``). Each replay resets
with the same seed and ``options={"hidden": h}``, h drawn from the task's ``hidden_space``, and executes the
same actions open loop: the scene, the gel noise and the actions are those of the recording, so only the
hidden variables differ, and every difference in the observations is their effect (before contact there is
none for variables only touch reveals). A replay ends when the actions run out or the task terminates or
truncates. Needs no torch: it is the env loop (``envs.run_episode``) and NumPy.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs import in_contact, run_episode, run_expert
from envs.episode import OBS_KEYS

#: ``since_contact`` of a step before the episode's first contact.
BEFORE_CONTACT = -1


@dataclass
class Replay:
    """One action sequence replayed under one draw of the hidden variables."""

    sequence: int
    """Index of the action sequence in the list replayed."""
    seed: int
    """The reset seed (the recording's)."""
    replay: int
    """Index of the hidden draw for this sequence."""
    hidden: dict[str, float]
    """``info["hidden"]`` at reset: the values set."""
    steps: dict[str, np.ndarray]
    """Observation key -> (T + 1, ...): reset's observation first, then one per executed action."""
    since_contact: np.ndarray
    """(T + 1,) int64: steps since the first step in contact (``envs.in_contact``: either pad indented),
    0 at that step, ``BEFORE_CONTACT`` before it."""


def record_sequences(env: gym.Env, seeds: list[int], noise: float = 0.1) -> list[tuple[int, np.ndarray]]:
    """``(seed, actions (T, 7))`` of the task's scripted expert from ``reset(seed)``, the executed actions
    (noise included)."""
    return [(int(s), np.stack(run_expert(env, s, noise=noise, keep=True).actions)) for s in seeds]


def sample_hidden(space: spaces.Dict, n: int, seed: int) -> list[dict[str, float]]:
    """``n`` draws of the hidden variables from ``space`` (the env's ``hidden_space``), seeded."""
    space = spaces.Dict(dict(space.spaces))  # a copy: seeding it leaves the env's space alone
    space.seed(seed)
    return [{k: v.item() for k, v in space.sample().items()} for _ in range(n)]


def time_since_contact(observations: list[dict]) -> np.ndarray:
    """(T,) int64: steps since the first observation in contact, ``BEFORE_CONTACT`` before it."""
    touching = [in_contact(obs) for obs in observations]
    first = touching.index(True) if any(touching) else len(touching)
    return np.array([t - first if t >= first else BEFORE_CONTACT for t in range(len(touching))], np.int64)


def replay(env: gym.Env, seed: int, actions: np.ndarray, hidden: dict[str, float],
           keys: tuple[str, ...] = OBS_KEYS) -> tuple[dict, list[dict]]:
    """Execute ``actions`` (T, 7) open loop from ``reset(seed=seed, options={"hidden": hidden})``: ``(info["hidden"],
    observations)``, up to T + 1 of them (fewer when the task terminates or truncates), each with ``keys``."""
    step = iter(actions)
    episode = run_episode(env, lambda obs: next(step), seed, keep=True, options={"hidden": hidden},
                          max_steps=len(actions))
    return episode.hidden, [{k: obs[k] for k in keys} for obs in episode.observations]


def counterfactual_replays(env: gym.Env, sequences: list[tuple[int, np.ndarray]], replays: int, seed: int,
                           keys: tuple[str, ...] = OBS_KEYS) -> Iterator[Replay]:
    """Each sequence of ``record_sequences`` replayed under ``replays`` hidden draws (``sample_hidden`` of the env's
    ``hidden_space``; sequence i's draws seeded with ``seed + i``), one ``Replay`` at a time.

    ``keys`` are the observation keys kept; the contact signal needs both ``tactile_depth_*``."""
    space = env.unwrapped.hidden_space
    if not len(space.spaces):
        raise ValueError(f"{env.spec.id if env.spec else env}: the task declares no hidden variables (an empty "
                         f"hidden_space): there is nothing to probe")
    keys = tuple(dict.fromkeys((*keys, "tactile_depth_left", "tactile_depth_right")))
    for i, (reset_seed, actions) in enumerate(sequences):
        for j, values in enumerate(sample_hidden(space, replays, seed + i)):
            hidden, observations = replay(env, reset_seed, actions, values, keys)
            steps = {k: np.stack([obs[k] for obs in observations]) for k in keys}
            yield Replay(i, reset_seed, j, hidden, steps, time_since_contact(observations))
