"""Recording scripted-expert episodes as arrays (what dataset collection runs in its workers).

Importing this module needs no torch, so worker processes start fast.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np

from envs.experts import make_expert

_ENVS: dict = {}

#: Observation keys recorded per step.
OBS_KEYS = ("rgb", "tactile_left", "tactile_right", "tactile_depth_left", "tactile_depth_right", "proprio")


def record_expert_episode(env_id: str, seed: int, env_kwargs: dict, noise: float) -> dict[str, np.ndarray]:
    """One episode of the task's expert from ``reset(seed=seed)``, its noise seeded with ``seed``.

    Returns arrays with one row per step: the observation keys (the observation the action was
    chosen from), ``action`` (T, 7) and ``success`` (T,), the task's success after that action.
    The env is made once per process and settings, and reused.
    """
    key = (env_id, json.dumps(env_kwargs, sort_keys=True))
    if key not in _ENVS:
        _ENVS[key] = gym.make(env_id, **env_kwargs)
    env = _ENVS[key]
    expert = make_expert(env, noise=noise, seed=seed)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    rows = {k: [] for k in (*OBS_KEYS, "action", "success")}
    while True:
        action = expert(obs)
        for k in OBS_KEYS:
            rows[k].append(obs[k])
        obs, _, terminated, truncated, info = env.step(action)
        rows["action"].append(action)
        rows["success"].append(bool(info["is_success"]))
        if terminated or truncated:
            return {k: np.stack(v) for k, v in rows.items()}
