"""Rolling out a policy or a scripted expert in a task, one episode at a time."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable

import gymnasium as gym
import numpy as np

import envs


@dataclass
class Episode:
    """What one episode gives: its seed, outcome and (optionally) the frames of a video."""

    task: str
    seed: int
    success: bool
    length: int
    ret: float
    sim_unstable: bool
    frames: list = field(default_factory=list, repr=False)
    observations: list = field(default_factory=list, repr=False)

    def record(self) -> dict:
        """The per-episode record stored in result files (no frames, no observations)."""
        out = asdict(self)
        out.pop("frames")
        out.pop("observations")
        return out


def run_episode(
    env: gym.Env,
    policy: Callable[[dict], np.ndarray],
    seed: int,
    reset_policy: Callable[[], None] | None = None,
    record_frames: bool = False,
    record_observations: bool = False,
) -> Episode:
    """One episode of ``policy`` from ``env.reset(seed=seed)`` to termination or truncation.
    ``record_frames`` keeps video frames, ``record_observations`` every observation (reset's first)."""
    obs, info = env.reset(seed=seed)
    if reset_policy is not None:
        reset_policy()
    frames = [envs.compose_frame(obs)] if record_frames else []
    observations = [obs] if record_observations else []
    ret, length, unstable = 0.0, 0, False
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        ret += float(reward)
        length += 1
        if record_frames:
            frames.append(envs.compose_frame(obs))
        if record_observations:
            observations.append(obs)
        if terminated or truncated:
            unstable = bool(info.get("sim_unstable", False))
            break
    task = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    return Episode(task, int(seed), bool(info["is_success"]), length, ret, unstable, frames, observations)


def run_expert(
    env: gym.Env, seed: int, noise: float = 0.1, record_frames: bool = False, record_observations: bool = False
) -> Episode:
    """One episode of the task's scripted expert; the expert's noise is seeded with ``seed`` too."""
    expert = envs.make_expert(env, noise=noise, seed=seed)
    return run_episode(env, expert, seed, reset_policy=expert.reset, record_frames=record_frames,
                       record_observations=record_observations)
