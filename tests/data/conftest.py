"""Synthetic episodes for the data-layer tests."""

import numpy as np
import pytest

from vtrl.data import write_episode
from envs import PROPRIO_DIM


def make_steps(length: int, seed: int, image: int = 8, tactile: int = 4) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "rgb": rng.integers(0, 256, (length, image, image, 3), dtype=np.uint8),
        "tactile_left": rng.integers(0, 256, (length, tactile, tactile, 3), dtype=np.uint8),
        "tactile_right": rng.integers(0, 256, (length, tactile, tactile, 3), dtype=np.uint8),
        "tactile_depth_left": rng.random((length, tactile, tactile), dtype=np.float32),
        "tactile_depth_right": rng.random((length, tactile, tactile), dtype=np.float32),
        "tactile_shear_left": rng.standard_normal((length, tactile, tactile, 2)).astype(np.float32),
        "tactile_shear_right": rng.standard_normal((length, tactile, tactile, 2)).astype(np.float32),
        "proprio": rng.standard_normal((length, PROPRIO_DIM)).astype(np.float32),
        "action": rng.uniform(-1, 1, (length, 7)).astype(np.float32),
        "success": np.arange(length) == length - 1,
    }


@pytest.fixture
def episode_files(tmp_path):
    """Five episodes: A (lengths 5, 3, 4; the second failed), B (lengths 6, 2)."""
    specs = [("A", 5, True), ("A", 3, False), ("A", 4, True), ("B", 6, True), ("B", 2, True)]
    files, steps = [], []
    for i, (task, length, success) in enumerate(specs):
        s = make_steps(length, seed=i)
        s["success"][:] = False
        s["success"][-1] = success
        steps.append(s)
        files.append(write_episode(tmp_path / f"ep{i}.npz", s, task, seed=i))
    return files, steps
