"""Loaded before every test module: ``envs`` first, so that MUJOCO_GL is set before anything (torchrl
included) imports MuJoCo. Every test runs with torch on one thread: results must not depend on a
thread count some earlier test left behind (evaluation and RL set 1 and keep it), and the suite runs
one test per core (``pytest -n 2``, scripts/test.sh)."""

import pytest

import envs  # noqa: F401


@pytest.fixture(autouse=True)
def one_torch_thread():
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
