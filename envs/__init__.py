"""Visuotactile MuJoCo manipulation tasks (Gymnasium API), importable without torch.

Importing ``envs`` registers the tasks::

    import gymnasium as gym
    import envs

    env = envs.make_env("InsertHole")               # EnvConfig fields as keyword overrides
    expert = envs.make_expert(env)                  # gym.make("vtrl/InsertHole-v1") works too
    episode = envs.run_expert(env, seed=0)          # the episode loop (envs.episode)
    envs.register_task("Reach", "mypkg.envs:mypkg/Reach-v0")   # any Gymnasium task, by name in the recipes

Rendering uses MuJoCo's offscreen renderer; set ``MUJOCO_GL=egl`` (the default chosen here when
unset) or ``osmesa`` on machines without EGL. MuJoCo reads the variable when it is first imported:
import ``envs`` before ``mujoco``, or set the variable in the shell.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

try:  # the sensor's C kernel, built in place by scripts/setup.sh
    from envs import _sensor  # noqa: E402, F401
except ImportError as error:
    raise ImportError(
        "envs._sensor (the tactile sensor's C kernel, envs/_sensor.c) expected built next to its source, found "
        f"none importable ({error}); fix: run `bash scripts/setup.sh` (or `python setup.py build_ext --inplace`)"
    ) from error

from envs.base import PROPRIO_DIM, VisuoTactileEnv, compose_frame  # noqa: E402
from envs.config import EnvConfig  # noqa: E402
from envs.episode import Episode, run_episode, run_expert  # noqa: E402
from envs.experts import ScriptedExpert, make_expert  # noqa: E402
from envs.registry import TASKS, Task, make_env, register_envs, register_task, resolve_task  # noqa: E402
from envs.touch import blank_touch, in_contact  # noqa: E402

register_envs()

__all__ = ["PROPRIO_DIM", "TASKS", "EnvConfig", "Episode", "blank_touch", "ScriptedExpert", "Task", "VisuoTactileEnv",
           "compose_frame", "in_contact", "make_env", "make_expert", "register_envs", "register_task", "resolve_task", "run_episode",
           "run_expert"]
