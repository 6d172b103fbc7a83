"""The tasks: their Gymnasium ids and registration, and the one env factory that every caller uses."""

from __future__ import annotations

import json

import gymnasium as gym

#: Task name -> (env id, entry point, max_episode_steps).
TASKS = {
    "LiftBottle": ("vtrl/LiftBottle-v1", "envs.tasks.lift_bottle:LiftBottleEnv", 120),
    "PullOutKey": ("vtrl/PullOutKey-v1", "envs.tasks.pull_out_key:PullOutKeyEnv", 120),
    "InsertHole": ("vtrl/InsertHole-v1", "envs.tasks.insert_hole:InsertHoleEnv", 120),
    "InsertHDMI": ("vtrl/InsertHDMI-v1", "envs.tasks.insert_hdmi:InsertHDMIEnv", 120),
}


def register_envs() -> None:
    """Register every task with Gymnasium (idempotent)."""
    for env_id, entry_point, max_steps in TASKS.values():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)


def make_env(task: str, **overrides) -> gym.Env:
    """The env of ``task`` (a ``TASKS`` name) with ``EnvConfig`` fields (and Gymnasium's ``make`` options, e.g.
    ``max_episode_steps``) as ``overrides``. ``vtrl``'s TorchRL envs wrap it."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}: expected one of {sorted(TASKS)} (envs.TASKS)")
    return gym.make(TASKS[task][0], **overrides)


_ENVS: dict = {}


def process_env(task: str, env_kwargs: dict | None = None) -> gym.Env:
    """``make_env(task, **env_kwargs)``, made once per process and reused: for worker processes that run
    many episodes."""
    key = (task, json.dumps(env_kwargs or {}, sort_keys=True))
    if key not in _ENVS:
        _ENVS[key] = make_env(task, **(env_kwargs or {}))
    return _ENVS[key]
