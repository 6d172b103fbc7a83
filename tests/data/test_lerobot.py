"""LeRobotDataset v3.0 export and import: arrays exact, video frames close, the layout LeRobot reads."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from vtrl.data import DatasetError, build_dataset, open_dataset, write_episode
from vtrl.data.lerobot import VideoSettings, export_lerobot, import_lerobot

from .conftest import make_steps

IMAGES = ("rgb", "rgb_wrist", "tactile_left", "tactile_right")


def smooth(length: int, h: int, w: int, seed: int) -> np.ndarray:
    """(T, h, w, 3) uint8 moving shading with a tint that varies more slowly: what cameras and gels see (noise
    would not survive any codec, and full-strength colour edges not 4:2:0's half-resolution chroma)."""
    y, x = np.mgrid[:h, :w] / max(h, w)
    t = np.arange(length)[:, None, None] / 10 + seed
    shade = 0.5 + 0.35 * np.sin(3 * x + t) * np.cos(4 * y - t / 2)
    channels = [shade + 0.1 * np.sin(x + y + t + 2 * c) for c in range(3)]
    return (np.stack(channels, -1) * 255).round().astype(np.uint8)


@pytest.fixture
def dataset(tmp_path):
    """Three episodes of two tasks, with a wrist camera and odd-sized tactile images (padded for 4:2:0)."""
    episodes = []
    for i, (task, length) in enumerate([("LiftBottle", 5), ("InsertHole", 3), ("LiftBottle", 4)]):
        steps = make_steps(length, seed=i, image=16, tactile=13)
        steps["tactile_depth_left"] = steps["tactile_depth_left"][:, :, :11].copy()  # (T, 13, 11) like the images
        steps["tactile_depth_right"] = steps["tactile_depth_right"][:, :, :11].copy()
        steps["tactile_shear_left"] = steps["tactile_shear_left"][:, :, :11].copy()
        steps["tactile_shear_right"] = steps["tactile_shear_right"][:, :, :11].copy()
        steps["rgb"], steps["rgb_wrist"] = smooth(length, 16, 16, i), smooth(length, 12, 16, i + 5)
        steps["tactile_left"], steps["tactile_right"] = smooth(length, 13, 11, i + 1), smooth(length, 13, 11, i + 2)
        episodes.append(write_episode(tmp_path / f"e{i}.npz", steps, task, seed=10 + i, hidden={"mass": i / 4}))
    return build_dataset(episodes, tmp_path / "ds", ["LiftBottle", "InsertHole"], bc_per_task=1, heldout_per_task=0)


def test_export_then_import_gives_identical_arrays_and_close_frames(tmp_path, dataset):
    lerobot = export_lerobot(dataset, tmp_path / "lr", fps=20)
    back = open_dataset(import_lerobot(lerobot, tmp_path / "back"), verify="full")
    ds = open_dataset(dataset)
    assert set(back.features) == set(ds.features) and back.tasks == ds.tasks
    assert [(e.task, e.seed, e.start, e.length, e.success, e.hidden) for e in back.episodes()] == \
        [(e.task, e.seed, e.start, e.length, e.success, e.hidden) for e in ds.episodes()]
    for key in ds.features:
        if key not in IMAGES:
            np.testing.assert_array_equal(back.td[key].numpy(), ds.td[key].numpy(), err_msg=key)
    for key in IMAGES:
        original, decoded = ds.td[key].numpy().astype(int), back.td[key].numpy().astype(int)
        assert decoded.shape == original.shape, key
        error = np.abs(decoded - original)
        assert error.mean() < 3 and np.percentile(error, 99) < 12, (key, error.mean(), np.percentile(error, 99))


def test_the_layout_is_lerobots(tmp_path, dataset):
    """Read with pyarrow alone, as LeRobot reads it: info.json, the episode table, tasks, rows, videos."""
    out = export_lerobot(dataset, tmp_path / "lr", fps=20, video=VideoSettings(crf=20))
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 20 and info["total_frames"] == 12
    assert info["total_episodes"] == 3 and info["total_tasks"] == 2
    features = info["features"]
    assert features["observation.images.tactile_left"]["dtype"] == "video"
    assert features["observation.images.tactile_left"]["shape"] == [13, 11, 3]
    assert features["observation.tactile_shear_left"] == {"dtype": "float32", "shape": [13, 11, 2], "names": None}
    assert features["action"]["shape"] == [7] and features["next.success"]["shape"] == [1]
    for name, spec in features.items():
        if spec["dtype"] == "video":
            assert (out / info["video_path"].format(video_key=name, chunk_index=0, file_index=0)).is_file(), name
    rows = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0))
    ds = open_dataset(dataset)
    np.testing.assert_array_equal(np.array(rows.column("action").to_pylist(), np.float32), ds.td["action"].numpy())
    depth = np.array(rows.column("observation.tactile_depth_right").to_pylist(), np.float32)  # nested lists (N, 13, 11)
    np.testing.assert_array_equal(depth, ds.td["tactile_depth_right"].numpy())
    assert rows.column("frame_index").to_pylist() == [0, 1, 2, 3, 4, 0, 1, 2, 0, 1, 2, 3]
    assert rows.column("timestamp").to_pylist()[:2] == [0.0, pytest.approx(0.05)]
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert [(e["dataset_from_index"], e["dataset_to_index"], e["tasks"]) for e in episodes] == \
        [(0, 5, ["LiftBottle"]), (5, 8, ["InsertHole"]), (8, 12, ["LiftBottle"])]
    assert episodes[1]["videos/observation.images.rgb/from_timestamp"] == pytest.approx(5 / 20)
    tasks = pq.read_table(out / "meta" / "tasks.parquet")
    assert tasks.to_pydict() == {"task_index": [0, 1], "task": ["LiftBottle", "InsertHole"]}
    assert tasks.schema.pandas_metadata["index_columns"] == ["task"]  # pandas (LeRobot) indexes the tasks by name
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert stats["action"]["max"] == pytest.approx(ds.td["action"].numpy().max(0).tolist())
    assert np.array(stats["observation.images.rgb"]["mean"]).shape == (3, 1, 1)


def test_foreign_names_a_key_map_and_data_without_success(tmp_path, dataset):
    """A dataset made elsewhere: no next.success column, names a key map renames."""
    out = export_lerobot(dataset, tmp_path / "lr", fps=20)
    info = json.loads((out / "meta" / "info.json").read_text())
    del info["features"]["next.success"]
    (out / "meta" / "info.json").write_text(json.dumps(info))
    data = out / info["data_path"].format(chunk_index=0, file_index=0)
    pq.write_table(pq.read_table(data).drop_columns(["next.success"]), data)
    with pytest.raises(DatasetError, match="no feature maps to success.*--assume-success"):
        import_lerobot(out, tmp_path / "a")
    keys = {"observation.images.rgb_wrist": "rgb_gripper", "observation.tactile_depth_left": "tactile_depth_right",
            "observation.tactile_depth_right": "tactile_depth_left"}
    back = open_dataset(import_lerobot(out, tmp_path / "b", key_map=keys, assume_success=True))
    assert "rgb_gripper" in back.features and "rgb_wrist" not in back.features
    np.testing.assert_array_equal(back.td["tactile_depth_right"].numpy(), open_dataset(dataset).td["tactile_depth_left"].numpy())
    assert back.td["success"].tolist() == [False] * 4 + [True] + [False] * 2 + [True] + [False] * 3 + [True]
    assert back.meta["source"]["keys"]["observation.images.rgb_wrist"] == "rgb_gripper"


def test_other_versions_and_missing_videos_are_refused(tmp_path, dataset):
    out = export_lerobot(dataset, tmp_path / "lr", fps=20)
    info = json.loads((out / "meta" / "info.json").read_text())
    (out / info["video_path"].format(video_key="observation.images.rgb", chunk_index=0, file_index=0)).unlink()
    with pytest.raises(DatasetError, match="observation.images.rgb/chunk-000/file-000.mp4 is missing"):
        import_lerobot(out, tmp_path / "a")
    info["codebase_version"] = "v2.1"
    (out / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="codebase_version 'v2.1'.*convert"):
        import_lerobot(out, tmp_path / "b")
    with pytest.raises(DatasetError, match="exists already"):
        export_lerobot(dataset, out)
