"""Visuotactile MuJoCo manipulation tasks (Gymnasium API), importable without torch.

Importing ``envs`` registers the tasks::

    import gymnasium as gym
    import envs

    env = gym.make("vtrl/InsertHole-v1")            # EnvConfig fields as keyword overrides
    expert = envs.make_expert(env)

Rendering uses MuJoCo's offscreen renderer; set ``MUJOCO_GL=egl`` (the default chosen here when
unset) or ``osmesa`` on machines without EGL. MuJoCo reads the variable when it is first imported:
import ``envs`` before ``mujoco``, or set the variable in the shell.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402

from envs.base import PROPRIO_DIM, VisuoTactileEnv, compose_frame  # noqa: E402
from envs.config import EnvConfig  # noqa: E402
from envs.experts import ScriptedExpert, make_expert  # noqa: E402
from envs.touch import blank_touch  # noqa: E402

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


register_envs()

__all__ = ["PROPRIO_DIM", "TASKS", "EnvConfig", "blank_touch", "ScriptedExpert", "VisuoTactileEnv", "compose_frame", "make_expert", "register_envs"]
