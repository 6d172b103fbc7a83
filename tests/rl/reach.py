"""A small task where a residual must read a hidden variable to succeed (the suite's story in 2-D, in microseconds).

A point starts at a random position; the goal hides at an offset o ~ U[-0.05, 0.05]^2 from the origin and
is revealed only in ``vt_feature`` (o / 0.05, as touch reveals a task's hidden variable). The "BC" base
action steers to the origin: ``base_action = clip(-2 * pos, -1, 1)``; the point moves by ``0.1 * action``.
Success (reward 1, terminated) within 0.02 of the goal; truncated after 40 steps. Alone the base succeeds
when the goal happens to lie near its path (about one episode in five); a residual alpha * r with
alpha = 0.1 moves the base's fixed point by 0.05 * r, so r = o / 0.05 solves every episode.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from torchrl.envs import Compose, GymWrapper, RewardSum, SerialEnv, StepCounter, TransformedEnv

import vtrl  # noqa: F401
from vtrl.rl.env import SuccessReader

SPACE = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)


class HiddenGoalReach(gym.Env):
    observation_space = gym.spaces.Dict({"vt_feature": SPACE, "proprio": SPACE,
                                         "base_action": gym.spaces.Box(-1, 1, (2,), np.float32)})
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def _obs(self):
        return {"vt_feature": (self.goal / 0.05).astype(np.float32), "proprio": self.pos.astype(np.float32),
                "base_action": np.clip(-2.0 * self.pos, -1, 1).astype(np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(-0.3, 0.3, 2)
        self.goal = self.np_random.uniform(-0.05, 0.05, 2)
        self.steps = 0
        return self._obs(), {"is_success": False}

    def step(self, action):
        self.pos = self.pos + 0.1 * np.clip(action, -1, 1)
        self.steps += 1
        success = bool(np.linalg.norm(self.pos - self.goal) < 0.02)
        return self._obs(), float(success), success, self.steps >= 40, {"is_success": success}


def make_one() -> GymWrapper:
    return GymWrapper(HiddenGoalReach()).set_info_dict_reader(SuccessReader())  # is_success, as make_task_env


def make_reach_env(num_envs: int = 2) -> TransformedEnv:
    return TransformedEnv(SerialEnv(num_envs, make_one), Compose(RewardSum(), StepCounter()))
