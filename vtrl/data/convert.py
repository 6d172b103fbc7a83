"""Bringing external recordings (e.g. from a real robot) into a vtrl dataset.

Input: a folder with one file per episode, either ``.npz`` in the episode-file format
(``vtrl.data.episode_file``) or HDF5 (``.h5``/``.hdf5``) holding datasets of the same names and
shapes (``action``, ``success`` and the features recorded, e.g. ``rgb``, ``tactile_left``, ``tactile_right``,
``tactile_depth_left``, ``tactile_depth_right``, ``tactile_shear_left``, ``tactile_shear_right``, ``proprio``)
and the attributes ``task`` (str) and optionally ``seed`` (int). Episodes are taken in file-name order.
The other importers (``vtrl.data.lerobot``, ``vtrl.data.robomimic``) end in :func:`publish_episodes` too. Example HDF5 layout::

    episode_0007.h5
      rgb                  (T, 64, 64, 3) uint8
      tactile_left         (T, 48, 36, 3) uint8    ... and the other keys
      attrs: task = "InsertHole", seed = 7

Reading HDF5 needs ``h5py`` (``pip install h5py``).
"""

from __future__ import annotations

import importlib.util
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from vtrl.data.dataset import DatasetError, build_dataset
from vtrl.data.episode_file import EPISODE_FIELDS, REQUIRED, EpisodeFileError, feature_spec, read_episode, write_episode

HDF5_SUFFIXES = (".h5", ".hdf5")


def import_episodes(src: str | Path, out: str | Path, tasks: list[str] | None = None, **split_sizes) -> Path:
    """Build a dataset at ``out`` from the episode files in ``src``.

    Args:
        src: folder of ``.npz`` or HDF5 episode files.
        out: dataset folder to publish (must not exist).
        tasks: the task list (``task_id`` indexes it); default: the files' tasks in order of appearance.
        split_sizes: ``bc_per_task`` and ``heldout_per_task`` (see ``build_dataset``).
    """
    src = Path(src)
    files = sorted(p for p in src.iterdir() if p.suffix == ".npz" or p.suffix in HDF5_SUFFIXES) if src.is_dir() else []
    if not files:
        raise FileNotFoundError(f"no .npz or HDF5 episode files in {src}")

    def episodes():
        for path in files:
            # an .npz is read whole, so that a malformed file is refused here
            yield read_episode(path) if path.suffix == ".npz" else _read_hdf5(path)

    return publish_episodes(episodes(), out, tasks, {"path": str(src.resolve()), "files": [p.name for p in files]},
                            **split_sizes)


def publish_episodes(episodes: Iterable[tuple[dict[str, np.ndarray], str, int, dict]], out: str | Path,
                     tasks: list[str] | None, source: dict, **split_sizes) -> Path:
    """Build a dataset at ``out`` from episodes (steps, task, seed, hidden), staged as episode files beside
    ``out``: every importer's last step.

    Args:
        episodes: each episode's steps (validated here, ``vtrl.data.episode_file``), task, seed (-1: unknown)
            and hidden variables ({}: unknown).
        out: dataset folder to publish (must not exist).
        tasks: the task list (``task_id`` indexes it); None: the episodes' tasks in order of appearance.
        source: where the episodes came from, kept in ``meta.json`` under ``source``.
        split_sizes: ``bc_per_task`` and ``heldout_per_task`` (see ``build_dataset``).
    """
    if Path(out).exists():  # refused before staging every episode (build_dataset would refuse it after)
        raise DatasetError(f"{out} exists already; pick another --out or delete it first")
    with tempfile.TemporaryDirectory(dir=Path(out).parent if Path(out).parent.exists() else None) as tmp:
        files, found = [], {}  # the staged episode files, and their tasks in order of appearance
        for i, (steps, task, seed, hidden) in enumerate(episodes):
            files.append(write_episode(Path(tmp) / f"{i:07d}.npz", steps, task, seed, hidden))  # validates the steps
            found.setdefault(task)
        if not files:
            raise EpisodeFileError(f"no episodes found in {source.get('path', source)}")
        task_list = list(tasks) if tasks is not None else list(found)
        missing = sorted(set(found) - set(task_list))
        if missing:
            raise ValueError(f"episodes of tasks {missing} are not in the given task list {task_list}")
        return build_dataset(files, out, task_list, {"source": source}, **split_sizes)


def map_keys(arrays: dict[str, np.ndarray], key_map: dict[str, str], source: str) -> dict[str, np.ndarray]:
    """An episode's steps from another format's per-step arrays: the importers' one renaming rule.

    ``key_map`` maps a source name to a feature (``vtrl.data.episode_file.FEATURES``); names it does not
    give are left out. Several sources mapped to one vector feature (e.g. a robot's end-effector position,
    orientation and gripper state to ``proprio``) are concatenated, in the map's order. Values are cast to
    the feature's dtype (floats to float32; numbers to bool where nonzero); a (T, 1) source of a per-step
    scalar (``success``) is flattened. Images must already be uint8.
    """
    parts: dict[str, list[np.ndarray]] = {}
    for name, key in key_map.items():
        if name not in arrays:
            continue
        dtype, tail = feature_spec(key)
        value = np.asarray(arrays[name])
        if tail == () and value.ndim == 2 and value.shape[1] == 1:
            value = value[:, 0]  # (T, 1) -> (T,)
        if dtype == np.bool_:
            value = value != 0 if value.dtype != np.bool_ else value
        elif dtype == np.uint8 and value.dtype != np.uint8:
            raise EpisodeFileError(f"{source}: {name} (for {key}) is {value.dtype}; images must be uint8 (0-255)")
        else:
            value = value.astype(dtype, copy=False)
        parts.setdefault(key, []).append(value)
    for key, values in parts.items():
        if len(values) > 1 and feature_spec(key)[1] != (None,):
            raise EpisodeFileError(f"{source}: several sources map to {key}; only vector features (proprio, action) "
                                   "are concatenated")
    return {key: values[0] if len(values) == 1 else np.concatenate(values, axis=-1) for key, values in parts.items()}


def _read_hdf5(path: Path) -> tuple[dict[str, np.ndarray], str, int, dict]:
    if importlib.util.find_spec("h5py") is None:
        raise ImportError(f"reading {path} needs h5py: pip install h5py")
    import h5py

    with h5py.File(path, "r") as f:
        missing = sorted(set(REQUIRED) - set(f.keys()))
        if missing or "task" not in f.attrs:
            raise EpisodeFileError(f"{path}: missing datasets {missing} or the 'task' attribute")
        steps = {k: f[k][()] for k in f.keys() if k not in EPISODE_FIELDS}
        task = f.attrs["task"]
        task = task.decode() if isinstance(task, bytes) else str(task)
        seed = int(f.attrs.get("seed", -1))
    return steps, task, seed, {}
