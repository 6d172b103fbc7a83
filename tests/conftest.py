"""Loaded before every test module: ``envs`` first, so that MUJOCO_GL is set before anything (torchrl
included) imports MuJoCo."""

import envs  # noqa: F401
