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
OBS_KEYS = (
    "rgb", "tactile_left", "tactile_right", "tactile_depth_left", "tactile_depth_right",
    "tactile_shear_left", "tactile_shear_right", "proprio",
)


def record_expert_episode(env_id: str, seed: int, env_kwargs: dict, noise: float) -> tuple[dict[str, np.ndarray], dict]:
    """One episode of the task's expert from ``reset(seed=seed)``, its noise seeded with ``seed``.

    Returns ``(steps, hidden)``: arrays with one row per step (the observation keys, the observation
    the action was chosen from; ``action`` (T, 7); ``success`` (T,), the task's success after that
    action), and the episode's hidden variables (``info["hidden"]`` at reset; never an observation).
    The env is made once per process and settings, and reused.
    """
    key = (env_id, json.dumps(env_kwargs, sort_keys=True))
    if key not in _ENVS:
        _ENVS[key] = gym.make(env_id, **env_kwargs)
    env = _ENVS[key]
    expert = make_expert(env, noise=noise, seed=seed)
    obs, info = env.reset(seed=seed)
    hidden = dict(info["hidden"])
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
            return {k: np.stack(v) for k, v in rows.items()}, hidden
