"""A tiny random-weight encoder (and its checkpoint) for the transform tests."""

import pytest
import torch

from encoders import Stage2Model, VTMuseEncoder, save_model
from tests.encoders.conftest import tiny_config

TASKS = ["LiftBottle", "PullOutKey", "InsertHole", "InsertHDMI"]


@pytest.fixture(autouse=True)
def _seed():
    """(torch runs on one thread in every test: tests/conftest.py.)"""
    torch.manual_seed(0)


@pytest.fixture
def encoder() -> VTMuseEncoder:
    """A Stage II deployable encoder with random weights, L = 5 and s = 2 (the defaults): N = 9 frames."""
    torch.manual_seed(0)
    return VTMuseEncoder(tiny_config()).eval().requires_grad_(False)


@pytest.fixture
def checkpoint(tmp_path):
    """A Stage II checkpoint folder with the pretraining recipe's task list."""
    cfg = tiny_config()
    torch.manual_seed(0)
    return save_model(tmp_path / "encoder", Stage2Model(cfg), cfg, stage=2, tasks=TASKS)
