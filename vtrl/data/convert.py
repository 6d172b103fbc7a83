"""Bringing external recordings (e.g. from a real robot) into a vtrl dataset.

Input: a folder with one file per episode, either ``.npz`` in the episode-file format
(``vtrl.data.episode_file``) or HDF5 (``.h5``/``.hdf5``) holding datasets of the same names and
shapes (``rgb``, ``tactile_left``, ``tactile_right``, ``tactile_depth_left``, ``tactile_depth_right``,
``tactile_shear_left``, ``tactile_shear_right``, ``proprio``, ``action``, ``success``) and the attributes ``task`` (str) and optionally ``seed``
(int). Episodes are taken in file-name order. Example HDF5 layout::

    episode_0007.h5
      rgb                  (T, 64, 64, 3) uint8
      tactile_left         (T, 48, 36, 3) uint8    ... and the other keys
      attrs: task = "InsertHole", seed = 7

Reading HDF5 needs ``h5py`` (``pip install h5py``).
"""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path

import numpy as np

from vtrl.data.dataset import build_dataset
from vtrl.data.episode_file import STEP_KEYS, EpisodeFileError, read_episode, write_episode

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
    with tempfile.TemporaryDirectory(dir=Path(out).parent if Path(out).parent.exists() else None) as tmp:
        npz, found = [], {}  # the episode files, and their tasks in order of appearance
        for i, path in enumerate(files):
            if path.suffix == ".npz":
                task = read_episode(path)[1]  # read whole: a malformed file is refused here
                npz.append(path)
            else:
                steps, task, seed = _read_hdf5(path)
                npz.append(write_episode(Path(tmp) / f"{i:07d}.npz", steps, task, seed))  # validates the steps
            found.setdefault(task)
        task_list = list(tasks) if tasks is not None else list(found)
        missing = sorted(set(found) - set(task_list))
        if missing:
            raise ValueError(f"episodes of tasks {missing} are not in the given task list {task_list}")
        meta = {"source": {"path": str(src.resolve()), "files": [p.name for p in files]}}
        return build_dataset(npz, out, task_list, meta, **split_sizes)


def _read_hdf5(path: Path) -> tuple[dict[str, np.ndarray], str, int]:
    if importlib.util.find_spec("h5py") is None:
        raise ImportError(f"reading {path} needs h5py: pip install h5py")
    import h5py

    with h5py.File(path, "r") as f:
        missing = sorted(set(STEP_KEYS) - set(f.keys()))
        if missing or "task" not in f.attrs:
            raise EpisodeFileError(f"{path}: missing datasets {missing} or the 'task' attribute")
        steps = {k: f[k][()] for k in STEP_KEYS}
        task = f.attrs["task"]
        task = task.decode() if isinstance(task, bytes) else str(task)
        seed = int(f.attrs.get("seed", -1))
    return steps, task, seed
