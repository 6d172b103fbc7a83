"""robomimic HDF5 files (written here in robomimic's layout) read into a vtrl dataset."""

import json

import h5py
import numpy as np
import pytest

from vtrl.data import DatasetError, open_dataset
from vtrl.data.robomimic import import_robomimic


def write_robomimic(path, lengths):
    """A robomimic file: data/demo_<n>/{actions, dones, rewards, obs/...}, float64 states as robomimic stores them."""
    demos = {}
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "Lift", "type": 1, "env_kwargs": {}})
        for n, length in lengths.items():
            rng = np.random.default_rng(n)
            demo = {"actions": rng.uniform(-1, 1, (length, 7)), "dones": (np.arange(length) == length - 1).astype(np.int64),
                    "rewards": (np.arange(length) == length - 1).astype(np.float64)}
            obs = {"agentview_image": rng.integers(0, 256, (length, 8, 8, 3), dtype=np.uint8),
                   "robot0_eye_in_hand_image": rng.integers(0, 256, (length, 6, 6, 3), dtype=np.uint8),
                   "robot0_eef_pos": rng.standard_normal((length, 3)), "robot0_eef_quat": rng.standard_normal((length, 4)),
                   "robot0_gripper_qpos": rng.standard_normal((length, 2)), "object": rng.standard_normal((length, 10))}
            group = data.create_group(f"demo_{n}")
            group.attrs["num_samples"] = length
            for k, v in demo.items():
                group[k] = v
            for k, v in obs.items():
                group[f"obs/{k}"] = v
            demos[n] = {**demo, **obs}
        f.create_group("mask")["train"] = np.array([b"demo_0"])
    return demos


def test_a_robomimic_file_reads_back_with_the_default_keys(tmp_path):
    demos = write_robomimic(tmp_path / "lift.hdf5", {0: 4, 10: 3, 2: 5})  # demo_10 comes after demo_2
    ds = open_dataset(import_robomimic(tmp_path / "lift.hdf5", tmp_path / "ds", bc_per_task=2, heldout_per_task=0),
                      verify="full")
    assert ds.tasks == ["Lift"] and [e.length for e in ds.episodes()] == [4, 5, 3]
    assert ds.features["rgb_wrist"]["shape"] == [6, 6, 3] and ds.features["proprio"]["shape"] == [9]
    assert "object" not in ds.features and "tactile_left" not in ds.features
    start = 0
    for n in (0, 2, 10):
        d, rows = demos[n], slice(start, start + len(demos[n]["actions"]))
        np.testing.assert_array_equal(ds.td["rgb"][rows].numpy(), d["agentview_image"])
        np.testing.assert_array_equal(ds.td["rgb_wrist"][rows].numpy(), d["robot0_eye_in_hand_image"])
        proprio = np.concatenate([d["robot0_eef_pos"], d["robot0_eef_quat"], d["robot0_gripper_qpos"]], -1)
        np.testing.assert_array_equal(ds.td["proprio"][rows].numpy(), proprio.astype(np.float32))
        np.testing.assert_array_equal(ds.td["action"][rows].numpy(), d["actions"].astype(np.float32))
        assert ds.td["success"][rows].tolist() == (d["dones"] == 1).tolist()
        start = rows.stop
    assert ds.meta["source"]["demos"] == ["demo_0", "demo_2", "demo_10"] and ds.meta["source"]["format"] == "robomimic"


def test_a_user_key_map_and_its_mistakes(tmp_path):
    demos = write_robomimic(tmp_path / "lift.hdf5", {0: 3, 1: 2})
    keys = {"actions": "action", "rewards": "success", "object": "proprio"}
    ds = open_dataset(import_robomimic(tmp_path / "lift.hdf5", tmp_path / "ds", key_map=keys, task="LiftCube"))
    assert ds.tasks == ["LiftCube"] and set(ds.features) - {"task_id", "episode", "step", "is_first", "is_last"} == \
        {"action", "success", "proprio"}
    np.testing.assert_array_equal(ds.td["proprio"][3:].numpy(), demos[1]["object"].astype(np.float32))
    with pytest.raises(DatasetError, match=r"nothing maps to \['success'\]"):
        import_robomimic(tmp_path / "lift.hdf5", tmp_path / "a", key_map={"actions": "action"})
    with pytest.raises(ValueError, match="'camera' is not a feature"):
        import_robomimic(tmp_path / "lift.hdf5", tmp_path / "b", key_map={**keys, "agentview_image": "camera"})
    with pytest.raises(ValueError, match="several sources map to rgb"):
        import_robomimic(tmp_path / "lift.hdf5", tmp_path / "c",
                         key_map={**keys, "agentview_image": "rgb", "robot0_eye_in_hand_image": "rgb"})
    assert not any(p.name.startswith(("a", "b", "c")) for p in tmp_path.iterdir())  # nothing half-written
