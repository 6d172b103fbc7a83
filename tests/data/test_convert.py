"""External recordings (.npz or HDF5 per episode) become a dataset."""

import h5py
import numpy as np
import pytest

from vtrl.data import open_dataset
from vtrl.data.convert import import_episodes

from .conftest import make_steps


def test_npz_folder_imports(tmp_path, episode_files):
    files, steps = episode_files
    ds = open_dataset(import_episodes(tmp_path, tmp_path / "out", bc_per_task=1, heldout_per_task=0))
    assert ds.tasks == ["A", "B"] and ds.meta["n_episodes"] == 5
    np.testing.assert_array_equal(ds.td["rgb"][:5].numpy(), steps[0]["rgb"])
    assert ds.meta["source"]["files"] == [f.name for f in files]


def test_hdf5_folder_imports(tmp_path):
    src = tmp_path / "rec"
    src.mkdir()
    originals = []
    for i, task in enumerate(["InsertHole", "InsertHole", "LiftBottle"]):
        steps = make_steps(3 + i, seed=i)
        originals.append(steps)
        with h5py.File(src / f"episode_{i:03d}.h5", "w") as f:
            for key, value in steps.items():
                f[key] = value
            f.attrs["task"] = task
    ds = open_dataset(import_episodes(src, tmp_path / "out", tasks=["LiftBottle", "InsertHole"]), verify="full")
    assert ds.tasks == ["LiftBottle", "InsertHole"] and [e.task for e in ds.episodes()] == ["InsertHole"] * 2 + ["LiftBottle"]
    assert [e.seed for e in ds.episodes()] == [-1, -1, -1]
    np.testing.assert_array_equal(ds.td["action"][7:].numpy(), originals[2]["action"])
    assert ds.td["task_id"][7:].tolist() == [0] * 5


def test_tasks_missing_from_the_list_are_refused(tmp_path, episode_files):
    with pytest.raises(ValueError, match=r"tasks \['B'\]"):
        import_episodes(tmp_path, tmp_path / "out", tasks=["A"])


def test_an_empty_folder_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no .npz or HDF5"):
        import_episodes(tmp_path / "empty", tmp_path / "out")
