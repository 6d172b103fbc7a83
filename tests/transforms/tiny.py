"""Picklable env factories with small images for the transform tests (``ParallelEnv`` workers import this)."""

import vtrl  # noqa: F401  (first: ``envs`` sets MUJOCO_GL before torchrl imports mujoco)
from torchrl.envs import GymEnv

#: The env sizes that match the tiny encoder config of ``tests/encoders/conftest.py``.
IMAGE_SIZE, TACTILE_SHAPE = 16, (8, 8)


def make_env(task: str = "LiftBottle", image_size: int = IMAGE_SIZE) -> GymEnv:
    return GymEnv(f"vtrl/{task}-v1", image_size=image_size, tactile_shape=TACTILE_SHAPE)
