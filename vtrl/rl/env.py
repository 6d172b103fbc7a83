"""The batched TorchRL env that RL trains in: ``ParallelEnv`` of a task, the frozen encoder on the batched side.

    env = make_rl_env("LiftBottle", encoder="runs/enc/checkpoint", num_envs=2, base=act_policy)
    td = env.reset()        # rgb, tactile_*, proprio, vt_feature, base_action, is_init, episode_reward, step_count

Transforms, in order: ``VTMuseTransform`` (``vt_feature``; one encoder batch for all envs), then with a
``base`` policy the ``BaseActionTransform`` (``base_action``: the frozen BC policy's action for the current
observation), ``InitTracker`` (``is_init``), ``RewardSum`` (``episode_reward``) and ``StepCounter``.
"""

from __future__ import annotations

import copy
import functools

import numpy as np
import torch
from torchrl.data import Categorical
from torchrl.envs import Compose, EnvBase, GymWrapper, InitTracker, ParallelEnv, RewardSum, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.libs.gym import default_info_dict_reader

import envs
from vtrl.policies import ACTPolicy
from vtrl.transforms import BaseActionTransform, VTMuseTransform
from vtrl.worker_process import die_with_parent


class SuccessReader(default_info_dict_reader):
    """Reads the step info's ``is_success`` (a Python bool for Gymnasium tasks) into ``is_success`` (1,) bool."""

    def __init__(self):
        super().__init__(["is_success"], spec={"is_success": Categorical(2, shape=(1,), dtype=torch.bool)})

    def __call__(self, info: dict, tensordict):
        if "is_success" not in info:
            raise KeyError(f"the env's info has no 'is_success' (found {sorted(info)}): a task must report whether "
                           f"the episode succeeded in info['is_success'], at reset and every step")
        return super().__call__({"is_success": np.asarray([bool(info["is_success"])])}, tensordict)


def make_task_env(task: str | envs.Task, env_kwargs: dict | None = None) -> GymWrapper:
    """``envs.make_env(task, **env_kwargs)`` as a TorchRL env that also writes ``is_success`` (the step info's,
    (1,) bool). Picklable through ``functools.partial``: a spawned ``ParallelEnv`` worker imports this module,
    hence ``envs`` first (which chooses MuJoCo's GL backend before mujoco loads), and, given an ``envs.Task``,
    ``make_env`` imports the module that registers its env id: pass ``envs.resolve_task(name)`` for a task
    registered in this process (``envs.register_task``), which the worker's ``envs`` does not know."""
    die_with_parent()  # a ParallelEnv worker (or a collector process stepping its env itself)
    env = envs.make_env(task, **(env_kwargs or {}))
    torch.set_num_threads(1)  # a worker's torch only converts arrays; spare the core its twin needs
    return GymWrapper(env).set_info_dict_reader(SuccessReader())


def make_rl_env(task: str | envs.Task, encoder: str | None, num_envs: int = 2, env_kwargs: dict | None = None,
                base: ACTPolicy | None = None, parallel: bool = True, *, device: torch.device | str = "cpu",
                amp: str = "none", compile: bool = False) -> EnvBase:
    """``num_envs`` copies of ``task`` (``ParallelEnv`` workers, or a ``SerialEnv`` with ``parallel=False``)
    with the VT-MUSE transform of the encoder checkpoint ``encoder`` and, given ``base``, its base actions.

    The envs step on the CPU; the encoder and a copy of ``base`` run on ``device``, with ``amp`` (and the
    encoder's frame ViTs compiled with ``compile``: ``vtrl.training.device``); their outputs come back float32
    on the CPU."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    die_with_parent()  # in a collector process (make_collector's backends but "direct"); in the trainer, nothing
    task = envs.resolve_task(task)  # the Task, whole, to the workers
    factory = functools.partial(make_task_env, task, env_kwargs)
    batched = (ParallelEnv if parallel else SerialEnv)(num_envs, factory)
    transforms = []
    if encoder is not None:
        transforms.append(VTMuseTransform.from_checkpoint(encoder, task.name, device=device, amp=amp, compile=compile))
    if base is not None:
        on_device = base if next(base.parameters()).device == torch.device(device) else copy.deepcopy(base).to(device)
        transforms.append(BaseActionTransform(on_device, amp=amp))
    transforms += [InitTracker(), RewardSum(), StepCounter()]
    return TransformedEnv(batched, Compose(*transforms))
