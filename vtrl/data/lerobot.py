"""LeRobotDataset v3.0, the format robot-learning datasets are shared in: export and import.

Written with pyarrow and PyAV (``pip install -e .[lerobot]``), not the lerobot package (which needs
torchvision). The layout, in one chunk and one file per stream (LeRobot splits files at 100 MB of data
and 200 MB of video; one file of each is a valid v3.0 dataset, and the importer reads several)::

    <out>/meta/info.json                              codebase_version "v3.0", fps, totals, path templates,
                                                      features (name -> dtype, shape, names; "video" for images)
    <out>/meta/tasks.parquet                          the task names (the index) -> task_index
    <out>/meta/episodes/chunk-000/file-000.parquet    one row per episode: episode_index, tasks, length,
                                                      dataset_from_index, dataset_to_index, data/ and
                                                      videos/<name>/ chunk and file indices, the videos'
                                                      from_timestamp and to_timestamp; vtrl/seed, vtrl/hidden
    <out>/meta/stats.json                             per feature: min, max, mean, std, count (images per
                                                      channel in [0, 1], as LeRobot's)
    <out>/data/chunk-000/file-000.parquet             one row per step: the array features (nested fixed-size
                                                      lists), timestamp, frame_index, episode_index, index,
                                                      task_index
    <out>/videos/<name>/chunk-000/file-000.mp4        each image feature, the episodes one after another

Images (the cameras and the tactile images) become H.264 videos in yuv420p, which every player reads:
lossy (``crf``), and an odd side is padded by one edge pixel for the 4:2:0 chroma and cropped on import.
Depth, shear, proprio, action and success stay exact arrays. Names, vtrl -> LeRobot: images
``observation.images.<key>``, ``proprio`` ``observation.state``, ``action``, ``success`` ``next.success``,
the others ``observation.<key>``; the import reverses this, and takes a key map for datasets made elsewhere.
"""

from __future__ import annotations

import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import av
import numpy as np

from encoders.atomic import publish_folder
from vtrl.data.convert import map_keys, publish_episodes
from vtrl.video import encode_h264
from vtrl.data.dataset import INDEX_KEYS, DatasetError, open_dataset
from vtrl.data.episode_file import feature_spec, is_image

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
#: vtrl keys with a LeRobot name of their own; images are observation.images.<key>, the rest observation.<key>.
NAMES = {"proprio": "observation.state", "action": "action", "success": "next.success"}
#: LeRobot's bookkeeping columns of every step.
STEP_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass(frozen=True)
class VideoSettings:
    """How images are encoded: H.264 (``libx264``), which browsers, W&B and LeRobot's decoders play."""

    pix_fmt: Literal["yuv420p", "yuv444p"] = "yuv420p"
    """``yuv420p``: chroma at half resolution, what browsers and LeRobot's decoders expect. ``yuv444p`` keeps full
    chroma, which matters for strong colour edges on small images (saturated 16 x 16 gradients at crf 0: mean
    error 3.7 of 255 against 0.4), but many players refuse it."""
    crf: int = 15
    """x264's constant rate factor: 0 is lossless in luma, 51 the worst (LeRobot's AV1 default is 30). At 15 the
    test's shaded 13 x 11 to 16 x 16 images come back within about 2.2 of 255 on average (``tests/data/test_lerobot``)."""


def lerobot_name(key: str) -> str:
    """The LeRobot feature name of a vtrl feature."""
    return NAMES.get(key) or (f"observation.images.{key}" if is_image(key) else f"observation.{key}")


def vtrl_key(name: str) -> str | None:
    """The vtrl feature a LeRobot name stands for by the naming rule (``lerobot_name`` reversed); None if none."""
    inverse = {v: k for k, v in NAMES.items()}
    key = inverse.get(name) or name.removeprefix("observation.images.").removeprefix("observation.")
    try:
        feature_spec(key)
    except ValueError:
        return None
    return key


def _modules():
    if importlib.util.find_spec("pyarrow") is None:
        raise ImportError("LeRobot datasets need pyarrow, which is not installed: pip install -e '.[lerobot]'")
    import pyarrow as pa
    import pyarrow.parquet as pq

    return pa, pq


# --------------------------------------------------------------------------- export
def export_lerobot(data: str | Path, out: str | Path, fps: float | None = None,
                   video: VideoSettings = VideoSettings()) -> Path:
    """Write the vtrl dataset at ``data`` as a LeRobotDataset v3.0 folder ``out``, published atomically.

    Args:
        data: a vtrl dataset folder (verified in full first: what is shared is what was collected).
        out: the folder to create; it must not exist.
        fps: frames per second of the steps; None: the collection's ``control_hz`` (20 if not recorded).
        video: how images are encoded.
    """
    pa, pq = _modules()
    out = Path(out)
    if out.exists():
        raise DatasetError(f"{out} exists already; pick another --out or delete it first")
    ds = open_dataset(data, verify="full")
    fps = float(fps or _control_hz(ds.meta))
    n = len(ds)
    keys = [k for k in ds.features if k not in INDEX_KEYS]
    videos = [k for k in keys if is_image(k)]
    episodes = ds.episodes()
    episode = ds.td["episode"].numpy()  # (N,)
    step = ds.td["step"].numpy()  # (N,)

    with publish_folder(out) as tmp:
        # ---- rows: the array features and LeRobot's bookkeeping columns
        columns = {lerobot_name(k): _nested(pa, ds.td[k].numpy()) for k in keys if k not in videos}
        columns.update(timestamp=pa.array((step / fps).astype(np.float32)), frame_index=pa.array(step),
                       episode_index=pa.array(episode), index=pa.array(np.arange(n, dtype=np.int64)),
                       task_index=pa.array(ds.td["task_id"].numpy()))
        _write_parquet(pq, pa.table(columns), tmp / DATA_PATH.format(chunk_index=0, file_index=0))
        for key in videos:
            path = tmp / VIDEO_PATH.format(video_key=lerobot_name(key), chunk_index=0, file_index=0)
            _encode(path, ds.td[key].numpy(), fps, video)

        # ---- episodes, tasks, stats, info
        table = {  # the episodes' rows
            "episode_index": [e.episode for e in episodes], "tasks": [[e.task] for e in episodes],
            "length": [e.length for e in episodes], "dataset_from_index": [e.start for e in episodes],
            "dataset_to_index": [e.start + e.length for e in episodes],
            "data/chunk_index": [0] * len(episodes), "data/file_index": [0] * len(episodes),
            "meta/episodes/chunk_index": [0] * len(episodes), "meta/episodes/file_index": [0] * len(episodes),
            "vtrl/seed": [e.seed for e in episodes],
            "vtrl/hidden": [json.dumps(e.hidden, sort_keys=True) for e in episodes],
        }
        for key in videos:
            name = lerobot_name(key)
            table.update({f"videos/{name}/chunk_index": [0] * len(episodes), f"videos/{name}/file_index": [0] * len(episodes),
                          f"videos/{name}/from_timestamp": [e.start / fps for e in episodes],
                          f"videos/{name}/to_timestamp": [(e.start + e.length) / fps for e in episodes]})
        _write_parquet(pq, pa.table(table), tmp / EPISODES_PATH)
        _write_parquet(pq, _tasks_table(pa, ds.tasks), tmp / "meta" / "tasks.parquet")
        stats = {lerobot_name(k): _stats(ds.td[k].numpy(), is_image(k)) for k in keys}
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=1))
        features = {lerobot_name(k): _feature(k, ds.features[k], fps, video) for k in keys}
        features.update({
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            **{c: {"dtype": "int64", "shape": [1], "names": None} for c in STEP_COLUMNS[1:]},
        })
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": "vtrl", "fps": int(fps) if fps.is_integer() else fps,
            "total_episodes": len(episodes), "total_frames": n, "total_tasks": len(ds.tasks),
            "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200,
            "splits": {"train": f"0:{len(episodes)}"}, "data_path": DATA_PATH, "video_path": VIDEO_PATH if videos else None,
            "features": features,
            "vtrl": {"source": str(ds.path.resolve())},
        }
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=1))
    return out


def _control_hz(meta: dict) -> float:
    configs = list(meta.get("env_config", {}).values())
    return float(configs[0]["control_hz"]) if configs and "control_hz" in configs[0] else 20.0


def _feature(key: str, spec: dict, fps: float, video: VideoSettings) -> dict:
    shape = spec["shape"] or [1]  # LeRobot gives per-step scalars the shape (1,)
    if not is_image(key):
        return {"dtype": spec["dtype"], "shape": shape, "names": None}
    h, w, c = shape
    return {"dtype": "video", "shape": shape, "names": ["height", "width", "channels"],
            "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                     "video.pix_fmt": video.pix_fmt, "video.is_depth_map": False, "video.fps": fps,
                     "video.channels": c, "has_audio": False}}


def _stats(values: np.ndarray, image: bool, rows: int = 4096) -> dict:
    """min, max, mean, std and count over the steps, read ``rows`` at a time: per element, or for images per
    channel of the values scaled to [0, 1] (shape (3, 1, 1), LeRobot's)."""
    lo = hi = total = squares = None
    for start in range(0, len(values), rows):
        x = values[start:start + rows].astype(np.float64)
        if image:
            x = x.reshape(-1, x.shape[-1]) / 255.0  # (b * H * W, 3)
        parts = (x.min(0), x.max(0), x.sum(0), (x * x).sum(0))
        lo, hi = (parts[0], parts[1]) if lo is None else (np.minimum(lo, parts[0]), np.maximum(hi, parts[1]))
        total, squares = (parts[2], parts[3]) if total is None else (total + parts[2], squares + parts[3])
    count = len(values) * (int(np.prod(values.shape[1:-1])) if image else 1)
    mean = total / count
    std = np.sqrt(np.maximum(squares / count - mean * mean, 0.0))
    shape = (-1, 1, 1) if image else values.shape[1:] or (1,)
    return {"min": lo.reshape(shape).tolist(), "max": hi.reshape(shape).tolist(), "mean": mean.reshape(shape).tolist(),
            "std": std.reshape(shape).tolist(), "count": [len(values)]}


def _nested(pa, values: np.ndarray):
    """(N, *shape) array -> a pyarrow array of N nested fixed-size lists (HF datasets' ArrayND layout)."""
    column = pa.array(values.reshape(-1))
    for size in reversed(values.shape[1:]):
        column = pa.FixedSizeListArray.from_arrays(column, size)
    return column


def _write_parquet(pq, table, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path)


def _tasks_table(pa, tasks: list[str]):
    """meta/tasks.parquet: ``task_index`` by task name. LeRobot reads it with pandas and takes the names from
    the frame's index, so the table carries the pandas metadata that makes ``task`` the index (what
    ``DataFrame.to_parquet`` writes; pandas itself is not needed)."""
    columns = [("task_index", "int64", "int64"), ("task", "unicode", "object")]
    meta = {"index_columns": ["task"], "column_indexes": [],
            "columns": [{"name": n, "field_name": n, "pandas_type": t, "numpy_type": d, "metadata": None} for n, t, d in columns],
            "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks, pa.string())})
    return table.replace_schema_metadata({b"pandas": json.dumps(meta).encode()})


def _encode(path: Path, frames: np.ndarray, fps: float, video: VideoSettings) -> None:
    """(N, H, W, 3) uint8 frames -> one MP4 stream, frame i at i / fps; odd sides padded by their edge pixels."""
    h, w = frames.shape[1:3]
    path.parent.mkdir(parents=True, exist_ok=True)
    padded = (np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge") for f in frames)  # (H', W', 3) each
    encode_h264(path, padded, fps, crf=video.crf, pix_fmt=video.pix_fmt)


# --------------------------------------------------------------------------- import
def import_lerobot(src: str | Path, out: str | Path, key_map: dict[str, str] | None = None,
                   tasks: list[str] | None = None, assume_success: bool = False, **split_sizes) -> Path:
    """Build a vtrl dataset at ``out`` from the LeRobotDataset v3.0 folder ``src``.

    Args:
        src: a LeRobotDataset v3.0 folder (``meta/info.json``, ``data/``, ``videos/``).
        out: dataset folder to publish (must not exist).
        key_map: LeRobot feature name -> vtrl feature, over the naming rule's defaults (``vtrl_key``), e.g.
            ``{"observation.images.top": "rgb", "observation.images.wrist": "rgb_wrist"}``; the features
            neither gives a vtrl name are left out (named in ``meta.json``, ``source.left_out``).
        tasks: the task list; None: the episodes' tasks in order of appearance.
        assume_success: for data without a success feature (``next.success``, or one mapped to ``success``),
            such as teleoperated demonstrations: count each episode a success at its last step.
        split_sizes: ``bc_per_task`` and ``heldout_per_task`` (see ``vtrl.data.build_dataset``).
    """
    pa, pq = _modules()
    src = Path(src)
    try:
        info = json.loads((src / "meta" / "info.json").read_text())
    except FileNotFoundError:
        raise DatasetError(f"{src}: meta/info.json is missing; this is not a LeRobotDataset folder") from None
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise DatasetError(f"{src}: codebase_version {info.get('codebase_version')!r}, this reader reads "
                           f"{CODEBASE_VERSION!r}: convert it with lerobot's convert_dataset_v21_to_v30 first")
    features, fps = info["features"], float(info["fps"])
    names = {n: k for n in features if n not in STEP_COLUMNS and (k := vtrl_key(n))}
    names.update(key_map or {})
    if "success" not in names.values() and not assume_success:
        raise DatasetError(f"{src}: no feature maps to success (features: {sorted(features)}); map one "
                           "(--keys NAME success) or pass --assume-success for demonstrations that all succeed")
    unusable = sorted(n for n in names if features.get(n, {}).get("dtype") == "image")
    if unusable:
        raise DatasetError(f"{src}: the features {unusable} are stored as images in the parquet files; only "
                           "videos and arrays are read: re-encode them as videos (lerobot's default)")
    absent = sorted(set(names) - set(features))
    if absent:
        raise DatasetError(f"{src}: the key map names {absent}, which are not among its features {sorted(features)}")
    task_names = _task_names(pq, src)
    rows = pa.concat_tables([pq.read_table(p) for p in sorted((src / "data").glob("chunk-*/file-*.parquet"))])
    rows = rows.sort_by("index")
    episode_table = pa.concat_tables([pq.read_table(p) for p in sorted((src / "meta" / "episodes").glob("chunk-*/*.parquet"))])
    episode_rows = sorted(episode_table.to_pylist(), key=lambda e: e["episode_index"])
    arrays = {n: _array(pa, rows.column(n), features[n]["shape"]) for n in names if features[n]["dtype"] != "video"}
    frames = _Frames(src, info, fps)

    def episodes():
        for e in episode_rows:
            first, last = e["dataset_from_index"], e["dataset_to_index"]
            step = {n: a[first:last] for n, a in arrays.items()}
            for n in names:
                if features[n]["dtype"] == "video":
                    step[n] = frames.episode(n, e)
            source = f"{src} episode {e['episode_index']}"
            steps = map_keys(step, names, source)
            if "success" not in steps:  # assume_success
                steps["success"] = np.arange(last - first) == last - first - 1
            task = e["tasks"][0] if e.get("tasks") else task_names[int(rows.column("task_index")[first].as_py())]
            seed, hidden = e.get("vtrl/seed"), e.get("vtrl/hidden")  # present in the exports of vtrl
            yield steps, task, -1 if seed is None else int(seed), json.loads(hidden) if hidden else {}

    left_out = sorted(set(features) - set(names) - set(STEP_COLUMNS))
    return publish_episodes(episodes(), out, tasks, {"path": str(src.resolve()), "format": f"LeRobotDataset {CODEBASE_VERSION}",
                                                    "keys": names, "left_out": left_out}, **split_sizes)


def _task_names(pq, src: Path) -> dict[int, str]:
    table = pq.read_table(src / "meta" / "tasks.parquet").to_pydict()
    names = table.get("task") or table.get("__index_level_0__")
    return dict(zip(table["task_index"], names))


def _array(pa, column, shape: list[int]) -> np.ndarray:
    """A parquet column of (nested) lists -> (N, *shape) array; a per-step scalar's shape (1,) is kept."""
    values = column.combine_chunks()
    while pa.types.is_list(values.type) or pa.types.is_large_list(values.type) or pa.types.is_fixed_size_list(values.type):
        values = values.flatten()
    return values.to_numpy(zero_copy_only=False).reshape(len(column), *shape)


class _Frames:
    """Decoded video files, one file per feature held at a time (episodes come in file order)."""

    def __init__(self, src: Path, info: dict, fps: float):
        self.src, self.info, self.fps = src, info, fps
        self.held: dict[str, tuple[Path, dict[int, np.ndarray]]] = {}

    def episode(self, name: str, e: dict) -> np.ndarray:
        """The (length, H, W, 3) uint8 frames of episode row ``e`` of video feature ``name``."""
        path = self.src / self.info["video_path"].format(video_key=name, chunk_index=e[f"videos/{name}/chunk_index"],
                                                         file_index=e[f"videos/{name}/file_index"])
        if name not in self.held or self.held[name][0] != path:
            self.held[name] = (path, self._decode(path))
        decoded = self.held[name][1]
        h, w = self.info["features"][name]["shape"][:2]
        first = round(e[f"videos/{name}/from_timestamp"] * self.fps)
        wanted = range(first, first + e["length"])
        missing = [i for i in wanted if i not in decoded]
        if missing:
            raise DatasetError(f"{path}: frames {missing[:5]}... of episode {e['episode_index']} are not in the video "
                               f"({len(decoded)} frames at {self.fps} fps); the file is truncated or its timestamps are off")
        return np.stack([decoded[i][:h, :w] for i in wanted])  # (T, H, W, 3), cropped of the padding

    def _decode(self, path: Path) -> dict[int, np.ndarray]:
        if not path.is_file():
            raise DatasetError(f"{path} is missing: the LeRobot dataset is incomplete")
        frames = {}
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            for picture in container.decode(stream):
                frames[round(float(picture.pts * stream.time_base) * self.fps)] = picture.to_ndarray(format="rgb24")
        return frames
