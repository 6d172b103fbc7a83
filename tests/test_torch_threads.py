"""The root conftest's autouse fixture: every test runs with torch on one thread, whatever thread count was set
before it (evaluation and RL set one and keep it), and leaves the count it found behind."""

import pytest
import torch


@pytest.fixture(scope="module")
def three_threads():
    """Three threads before each test of this module (a module fixture is set up before the autouse one)."""
    before = torch.get_num_threads()
    torch.set_num_threads(3)
    yield
    assert torch.get_num_threads() == 3, "the autouse fixture did not restore the thread count it found"
    torch.set_num_threads(before)


def test_a_test_runs_on_one_torch_thread_and_what_it_sets_is_undone(three_threads):
    assert torch.get_num_threads() == 1
    torch.set_num_threads(2)  # undone after the test: three_threads checks it
