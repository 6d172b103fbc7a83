"""Residual PPO on the hidden-goal reach task, as a script (the kill-and-resume test runs it as a subprocess).

    python -m tests.rl.train_reach OUT FRAMES
"""

import sys

import torch

import vtrl  # noqa: F401
from vtrl.rl import ResidualAgent, ResidualConfig
from vtrl.rl.ppo import PPOConfig, ResidualPPO

from .reach import make_reach_env

NUM_ENVS = 4


def make_trainer(out, lr: float = 3e-4, frames_per_batch: int = 1024) -> ResidualPPO:
    torch.manual_seed(0)
    agent = ResidualAgent(ResidualConfig(hidden_sizes=(64, 64), vt_feature_dim=2, proprio_dim=2, action_dim=2,
                                         log_std_init=-1.0))
    config = PPOConfig(num_envs=NUM_ENVS, frames_per_batch=frames_per_batch, minibatch_size=256, lr=lr, gamma=0.95,
                       eval_at_start=False)
    return ResidualPPO(config, agent, lambda: make_reach_env(NUM_ENVS), out)


if __name__ == "__main__":
    torch.set_num_threads(1)
    make_trainer(sys.argv[1]).fit(int(sys.argv[2]))
