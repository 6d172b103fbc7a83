"""Scripted experts for every task that has one: ``make_expert(env)``."""

from __future__ import annotations

import importlib

import gymnasium as gym

from envs.experts.base import ScriptedExpert
from envs.registry import TASKS, Task, resolve_task


def _entry_point(task: Task) -> str | None:
    """``"module:Class"`` of the env class that ``task`` makes (its Gymnasium entry point)."""
    entry = gym.spec(task.env_id).entry_point
    return entry if isinstance(entry, str) or entry is None else f"{entry.__module__}:{entry.__qualname__}"


def make_expert(env, noise: float = 0.1, seed: int | None = None, touch: bool = True,
                task: str | Task | None = None) -> ScriptedExpert:
    """The scripted expert of ``env``'s task (``env`` may be wrapped).

    Args:
        env: an env made by ``envs.make_env``/``gymnasium.make``, or a task class.
        noise: standard deviation of the Gaussian noise on the motion dimensions of the action.
        seed: seed of the noise generator.
        touch: ``False`` for the touch-blind variant, which acts on its prior where the full
            expert acts on what it feels (see ``envs.experts.base``).
        task: the task (``envs.resolve_task``'s forms); None: the registered task whose env class ``env`` is.
    """
    if task is None:
        cls = type(env.unwrapped)
        path = f"{cls.__module__}:{cls.__qualname__}"
        matches = [t for t in TASKS.values() if t.expert and _entry_point(t) == path]
        if not matches:
            raise ValueError(f"no scripted expert for {cls.__name__}: experts exist for the tasks "
                             f"{sorted(t.name for t in TASKS.values() if t.expert)} (envs.register_task(..., expert=) "
                             f"adds one)")
        task = matches[0]
    task = resolve_task(task)
    if task.expert is None:
        raise ValueError(f"task {task.name!r} has no scripted expert: register it with envs.register_task(..., expert=)")
    module, cls = task.expert.split(":")
    return getattr(importlib.import_module(module), cls)(env, noise=noise, seed=seed, touch=touch)


__all__ = ["ScriptedExpert", "make_expert"]
