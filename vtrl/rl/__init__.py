"""Residual RL over a frozen BC policy, on TorchRL: the batched env, the residual agent, PPO.

    env = make_rl_env(task, encoder, num_envs=2, env_kwargs=..., base=ACTPolicy.from_pretrained(bc_dir))
    agent = ResidualAgent.for_base(base)          # a = a_base + 0.1 r, equal to the BC policy at init
"""

import vtrl  # noqa: F401  (first: sets MUJOCO_GL before torchrl imports mujoco)
from vtrl.rl.env import make_rl_env, make_task_env
from vtrl.rl.residual import ResidualAgent, ResidualConfig, ResidualPolicy

__all__ = ["ResidualAgent", "ResidualConfig", "ResidualPolicy", "make_rl_env", "make_task_env"]
