"""The episode loop: one episode of any ``act(obs) -> action`` in a task, from ``reset(seed=seed)``.

Everything that runs episodes runs :func:`run_episode`: dataset collection (``record_expert_episode``, in
worker processes), the demos and blind ceilings (``run_expert``), evaluation (``vtrl.evaluation`` wraps
a policy and its env transforms into an ``act``) and the probes' counterfactual replays (a recorded action
sequence under other hidden values: ``options``, ``max_steps``). Importing this module needs no torch, so
worker processes start fast.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from envs.experts import make_expert
from envs.registry import Task, process_env

#: Observation keys ``record_expert_episode`` records per step.
OBS_KEYS = (
    "rgb", "tactile_left", "tactile_right", "tactile_depth_left", "tactile_depth_right",
    "tactile_shear_left", "tactile_shear_right", "proprio",
)


@dataclass
class Episode:
    """One episode: its seed and outcome, its hidden variables and, when kept, its trajectory."""

    seed: int
    success: bool
    """``info["is_success"]`` after the last action (the tasks terminate on success)."""
    length: int
    ret: float
    sim_unstable: bool
    """The episode was truncated because the simulation diverged."""
    hidden: dict = field(default_factory=dict, repr=False)
    """``info["hidden"]`` at reset: what only touch reveals (never an observation); {} for a task without it."""
    observations: list = field(default_factory=list, repr=False)
    """With ``keep``: the T + 1 observations, reset's first."""
    actions: list = field(default_factory=list, repr=False)
    """With ``keep``: the T actions executed, each chosen from ``observations[t]``."""
    labels: list = field(default_factory=list, repr=False)
    """With ``keep``, for a scripted expert (``run_expert``): its T actions before the execution noise."""
    successes: list = field(default_factory=list, repr=False)
    """With ``keep``: ``info["is_success"]`` after each of the T actions."""

    def record(self) -> dict:
        """The per-episode record that result files store: the outcome, no trajectory."""
        return {"seed": self.seed, "success": self.success, "length": self.length, "ret": self.ret,
                "sim_unstable": self.sim_unstable}


def run_episode(env: gym.Env, act: Callable[[dict], np.ndarray], seed: int,
                reset: Callable[[], None] | None = None, keep: bool = False, options: dict | None = None,
                max_steps: int | None = None) -> Episode:
    """One episode of ``act`` from ``env.reset(seed=seed, options=options)`` to termination or truncation, or
    after ``max_steps`` actions. ``reset`` is called after ``env.reset`` (an actor's episode start); ``keep``
    keeps the observations, actions and successes."""
    obs, info = env.reset(seed=seed, options=options)
    if reset is not None:
        reset()
    episode = Episode(int(seed), False, 0, 0.0, False, dict(info.get("hidden", {})), [obs] if keep else [])
    while True:
        action = act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        if "is_success" not in info:
            raise KeyError(f"the env's step info has no 'is_success' (found {sorted(info)}): a task must report whether "
                           f"the episode succeeded in info['is_success'] at every step")
        episode.ret += float(reward)
        episode.length += 1
        if keep:
            episode.observations.append(obs)
            episode.actions.append(action)
            episode.successes.append(bool(info["is_success"]))
        if terminated or truncated or episode.length == max_steps:
            episode.success = bool(info["is_success"])
            episode.sim_unstable = bool(info.get("sim_unstable", False))
            return episode


def run_expert(env: gym.Env, seed: int, noise: float = 0.1, keep: bool = False, task: str | Task | None = None) -> Episode:
    """One episode of the task's scripted expert (``make_expert(env, task=task)``); the expert's noise is seeded
    with ``seed`` too. With ``keep``, ``labels`` holds the expert's actions before the noise
    (``ScriptedExpert.intended``)."""
    expert = make_expert(env, noise=noise, seed=seed, task=task)
    labels = []

    def act(obs):
        action = expert(obs)
        labels.append(expert.intended)
        return action

    episode = run_episode(env, act, seed, reset=expert.reset, keep=keep)
    episode.labels = labels if keep else []
    return episode


def record_expert_episode(task: str | Task, seed: int, env_kwargs: dict, noise: float) -> tuple[dict[str, np.ndarray], dict]:
    """One episode of the task's expert (``run_expert``) as arrays, what dataset collection stores.

    Returns ``(steps, hidden)``: arrays with one row per step (the observation keys, the observation
    the action was chosen from; ``action`` (T, 7), the expert's action before the execution noise,
    the label behaviour cloning learns (DART; the executed action is that plus the noise drawn from
    the seed); ``success`` (T,), the task's success after the executed action), and the episode's
    hidden variables.
    """
    episode = run_expert(process_env(task, env_kwargs), seed, noise, keep=True, task=task)
    steps = {k: np.stack([obs[k] for obs in episode.observations[:-1]]) for k in OBS_KEYS}
    steps.update(action=np.stack(episode.labels), success=np.array(episode.successes))
    return steps, episode.hidden
