"""The tasks: the built-in ones, any Gymnasium task registered with ``register_task``, and the one env factory
that every caller uses.

    envs.register_task("Reach", "mypkg.envs:mypkg/Reach-v0", expert="mypkg.experts:ReachExpert")
    env = envs.make_env("Reach")                     # or a Gymnasium id: envs.make_env("mypkg/Reach-v0")

A task is a picklable ``Task`` of strings, so that worker processes receive it whole: a spawned worker
knows none of this process's registrations, and ``make_env(task)`` first imports ``task.module``, the
module whose import registers its env id with Gymnasium (``envs`` for the built-ins).
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass

import gymnasium as gym

#: Built-in task name -> (env id, entry point, max_episode_steps, scripted expert "module:Class").
BUILTIN_TASKS = {
    "LiftBottle": ("vtrl/LiftBottle-v1", "envs.tasks.lift_bottle:LiftBottleEnv", 120,
                   "envs.experts.lift_bottle:LiftBottleExpert"),
    "PullOutKey": ("vtrl/PullOutKey-v1", "envs.tasks.pull_out_key:PullOutKeyEnv", 120,
                   "envs.experts.pull_out_key:PullOutKeyExpert"),
    "InsertHole": ("vtrl/InsertHole-v1", "envs.tasks.insert_hole:InsertHoleEnv", 120,
                   "envs.experts.insert_hole:InsertHoleExpert"),
    "InsertHDMI": ("vtrl/InsertHDMI-v1", "envs.tasks.insert_hdmi:InsertHDMIEnv", 120,
                   "envs.experts.insert_hdmi:InsertHDMIExpert"),
    "PressToaster": ("vtrl/PressToaster-v1", "envs.tasks.press_toaster:PressToasterEnv", 100,
                     "envs.experts.press_toaster:PressToasterExpert"),
    "PullOutDrawer": ("vtrl/PullOutDrawer-v1", "envs.tasks.pull_out_drawer:PullOutDrawerEnv", 120,
                      "envs.experts.pull_out_drawer:PullOutDrawerExpert"),
    "InsertTube": ("vtrl/InsertTube-v1", "envs.tasks.insert_tube:InsertTubeEnv", 120,
                   "envs.experts.insert_tube:InsertTubeExpert"),
    "WipeBoard": ("vtrl/WipeBoard-v1", "envs.tasks.wipe_board:WipeBoardEnv", 150,
                  "envs.experts.wipe_board:WipeBoardExpert"),
}


@dataclass(frozen=True)
class Task:
    """A task the recipes can run: a Gymnasium env and, optionally, its scripted expert."""

    name: str
    """What the recipes' ``--task`` names it."""
    env_id: str
    """Its Gymnasium id (``vtrl/LiftBottle-v1``)."""
    module: str | None = None
    """The module whose import registers ``env_id`` with Gymnasium (``envs`` for the built-ins); ``make_env``
    imports it first, in whatever process it runs. None: the id is registered wherever Gymnasium is imported."""
    expert: str | None = None
    """``"module:Class"`` of its scripted expert, built as ``Class(env, noise=, seed=, touch=)``
    (``envs.experts.ScriptedExpert``); None: the task has none (it can be trained on, not collected)."""

    @property
    def gym_id(self) -> str:
        """The id in Gymnasium's ``"module:env_id"`` form: ``gym.make(task.gym_id)`` works in any process."""
        return f"{self.module}:{self.env_id}" if self.module else self.env_id


#: Task name -> Task: the built-ins, then what ``register_task`` adds.
TASKS: dict[str, Task] = {name: Task(name, env_id, "envs", expert)
                          for name, (env_id, _, _, expert) in BUILTIN_TASKS.items()}


def register_envs() -> None:
    """Register every built-in task with Gymnasium (idempotent)."""
    for env_id, entry_point, max_steps, _ in BUILTIN_TASKS.values():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)


def _spec(gym_id: str) -> gym.envs.registration.EnvSpec:
    """The Gymnasium spec of ``gym_id`` (``"module:env_id"`` imports the module first)."""
    module, env_id = gym_id.split(":", 1) if ":" in gym_id else (None, gym_id)
    if module is not None:
        importlib.import_module(module)
    if env_id not in gym.registry:
        raise ValueError(f"{env_id!r} is not a registered Gymnasium id: register it (gym.register) in the module "
                         f"that defines it and pass 'module:{env_id}', so that every process imports that module")
    return gym.spec(env_id)


def register_task(name: str, env_id: str, expert: str | type | None = None) -> Task:
    """Make the Gymnasium task ``env_id`` a task the recipes run as ``name``.

    Args:
        name: the task's name (``--task NAME``); a built-in's name is refused.
        env_id: its Gymnasium id; as ``"module:env_id"`` (Gymnasium's form) when a module must be imported to
            register it, which worker processes then import too.
        expert: its scripted expert: a class, or ``"module:Class"``, built as ``Class(env, noise=, seed=, touch=)``.

    The observation must hold the keys its consumers read (``rgb``, ``tactile_left``, ``tactile_right`` for the
    VT-MUSE encoder, ``proprio`` for the policies); ``info["is_success"]`` must say whether an episode succeeded.
    """
    if name in BUILTIN_TASKS:
        raise ValueError(f"{name!r} is a built-in task; register yours under another name")
    spec = _spec(env_id)
    module = env_id.split(":", 1)[0] if ":" in env_id else None
    if isinstance(expert, type):
        expert = f"{expert.__module__}:{expert.__qualname__}"
    if expert is not None and ":" not in expert:
        raise ValueError(f"expert: expected a class or 'module:Class', found {expert!r}")
    TASKS[name] = Task(name, spec.id, module, expert)
    return TASKS[name]


def resolve_task(task: str | Task) -> Task:
    """The ``Task`` of ``task``: a ``Task``, a registered name, or a Gymnasium id (``"module:env_id"`` or one
    Gymnasium knows), which becomes a task without an expert named by its id."""
    if isinstance(task, Task):
        return task
    if task in TASKS:
        return TASKS[task]
    try:
        spec = _spec(task)
    except (ValueError, ModuleNotFoundError):
        raise ValueError(f"unknown task {task!r}: expected a registered task ({sorted(TASKS)}; envs.register_task "
                         f"adds one) or a Gymnasium id ('module:env_id' when a module registers it)") from None
    known = [t for t in TASKS.values() if t.env_id == spec.id]
    return known[0] if known else Task(task, spec.id, task.split(":", 1)[0] if ":" in task else None)


def make_env(task: str | Task, **overrides) -> gym.Env:
    """The env of ``task`` (``resolve_task``'s forms) with ``overrides`` as ``gym.make`` keyword arguments
    (``EnvConfig`` fields for the built-ins, and Gymnasium's options, e.g. ``max_episode_steps``). ``vtrl``'s
    TorchRL envs wrap it."""
    return gym.make(resolve_task(task).gym_id, **overrides)


_ENVS: dict = {}


def process_env(task: str | Task, env_kwargs: dict | None = None) -> gym.Env:
    """``make_env(task, **env_kwargs)``, made once per process and reused: for worker processes that run
    many episodes."""
    key = (resolve_task(task), json.dumps(env_kwargs or {}, sort_keys=True))
    if key not in _ENVS:
        _ENVS[key] = make_env(key[0], **(env_kwargs or {}))
    return _ENVS[key]
