"""A tiny random-weight encoder (and its checkpoint) for the transform tests."""

import pytest
import torch

from encoders import Stage2Model, VTMuseEncoder, save_checkpoint
from tests.encoders.conftest import tiny_config

TASKS = ["LiftBottle", "PullOutKey", "InsertHole", "InsertHDMI"]


@pytest.fixture(autouse=True)
def _seed_and_one_thread():
    """Tiny tensors gain nothing from intra-op threads; on a shared 2-core machine their spin-waits
    make each op many times slower when another process holds a core."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    yield
    torch.set_num_threads(threads)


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
    return save_checkpoint(tmp_path / "encoder", Stage2Model(cfg), cfg, stage=2, extra={"tasks": TASKS})
