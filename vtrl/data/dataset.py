"""Demonstration datasets: a memory-mapped TensorDict (one row per step) plus ``meta.json``.

Layout of a dataset folder::

    <name>/meta.json        what the rows are: tasks, features with shapes and dtypes, episodes, seeds,
                            env ids and config, expert settings, failures, splits, file checksums
    <name>/td/              TensorDict.memmap folder: one .memmap file per feature

Rows carry the features the episodes have (``vtrl.data.episode_file.FEATURES``: ``action`` and
``success`` always; the suite's collections also ``rgb``, ``tactile_left``/``_right``, their depth and
shear maps and ``proprio``; imported data may lack some or add cameras ``rgb_<name>``) and the
bookkeeping keys ``task_id``, ``episode``, ``step``, ``is_first``, ``is_last``. ``meta.json`` declares
them, LeRobot-style, under ``features`` (key -> shape and dtype), so the action dimension and the
cameras are read from the data. Format 1 (before features were optional, where they were listed under
``keys``) is still read.

A dataset is assembled aside (``encoders.atomic.publish_folder``) and renamed into place when complete, so
a folder under its final name is always whole. ``open_dataset`` refuses a folder whose files or
metadata disagree, naming the problem.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tensordict import MemoryMappedTensor, TensorDict

from encoders.atomic import file_sha256, publish_folder, unfinished
from vtrl.data.episode_file import episode_length, read_episode

FORMAT_VERSION = 2
READS = (1, 2)  # format 1 listed the then-fixed features under "keys"
INDEX_KEYS = {"task_id": torch.int64, "episode": torch.int64, "step": torch.int64, "is_first": torch.bool, "is_last": torch.bool}
SPLITS = ("bc", "pretrain", "heldout")


class DatasetError(ValueError):
    """A dataset folder is missing, truncated, corrupted or inconsistent with its metadata."""


@dataclass(frozen=True)
class Episode:
    """One episode's entry in ``meta.json``."""

    episode: int
    task: str
    seed: int
    start: int
    length: int
    success: bool
    hidden: dict = field(default_factory=dict)
    """The episode's hidden variables (name -> value), for probes and counterfactual tests; {} if unknown."""


def build_dataset(
    episode_files: list[Path],
    out: str | Path,
    tasks: list[str],
    meta: dict | None = None,
    bc_per_task: int = 50,
    heldout_per_task: int = 10,
) -> Path:
    """Assemble episode files, in the given order, into a dataset published atomically at ``out``.

    Args:
        episode_files: ``.npz`` episode files (see ``vtrl.data.episode_file``).
        out: the dataset folder to create; it must not exist.
        tasks: the task list; ``task_id`` is an index into it.
        meta: extra metadata stored in ``meta.json`` (env config, expert settings, failures...).
        bc_per_task: the behaviour-cloning split: the first so many successful episodes per task (50 by default,
            the paper's demonstrations per task; the converters pass theirs on or leave it to this default).
        heldout_per_task: the held-out split: the last so many of the remaining episodes per task (10 by default).
    """
    out = Path(out)
    if out.exists():
        raise DatasetError(f"{out} exists already; pick another --out or delete it first")
    if not episode_files:
        raise DatasetError("no episodes to write: collect or convert at least one episode")
    # Pass 1: lengths and features, from the files' cheap keys and the first file's arrays.
    first, _, _, _ = read_episode(episode_files[0])
    tails = {k: tuple(v.shape[1:]) for k, v in first.items()}
    row_keys = {**{k: torch.from_numpy(v[:0]).dtype for k, v in first.items()}, **INDEX_KEYS}
    lengths = []
    for path in episode_files:
        lengths.append(episode_length(path))
    total = int(sum(lengths))

    with publish_folder(out) as tmp:
        (tmp / "td").mkdir(parents=True)
        td = TensorDict(
            {
                k: MemoryMappedTensor.empty((total, *tails.get(k, ())), dtype=dtype,
                                            filename=tmp / "td" / f"{k}.memmap")
                for k, dtype in row_keys.items()
            },
            batch_size=[total],
        )
        episodes, start = [], 0
        for index, path in enumerate(episode_files):
            steps, task, seed, hidden = read_episode(path)
            if set(steps) != set(tails):
                raise DatasetError(f"{path}: has the features {sorted(steps)}, the first episode {sorted(tails)}; "
                                   "every episode of a dataset must have the same ones")
            for key, tail in tails.items():
                if steps[key].shape[1:] != tail:
                    raise DatasetError(f"{path}: {key} has shape {steps[key].shape[1:]} per step, the first episode "
                                       f"{tail}")
            if task not in tasks:
                raise DatasetError(f"{path}: task {task!r} is not in the task list {tasks}")
            n = len(steps["action"])
            rows = slice(start, start + n)
            for key in tails:
                td[key][rows] = torch.from_numpy(steps[key])
            td["task_id"][rows] = tasks.index(task)
            td["episode"][rows] = index
            td["step"][rows] = torch.arange(n)
            td["is_first"][rows] = torch.arange(n) == 0
            td["is_last"][rows] = torch.arange(n) == n - 1
            episodes.append(Episode(index, task, seed, start, n, bool(steps["success"][-1]), hidden).__dict__)
            start += n
        td.memmap_(tmp / "td", existsok=True)  # writes tensordict's own index of the memmap files

        full_meta = {
            "format_version": FORMAT_VERSION,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "tasks": list(tasks),
            "n_rows": total,
            "n_episodes": len(episodes),
            "features": {k: {"shape": list(tails.get(k, ())), "dtype": str(d).removeprefix("torch.")}
                         for k, d in row_keys.items()},
            "splits": {"bc_per_task": bc_per_task, "heldout_per_task": heldout_per_task},
            "episodes": episodes,
            "checksums": {k: file_sha256(tmp / "td" / f"{k}.memmap") for k in row_keys},
            **(meta or {}),
        }
        (tmp / "meta.json").write_text(json.dumps(full_meta, indent=1))
    return out


class Dataset:
    """An opened dataset: ``.td`` (memory-mapped rows), ``.meta`` (the metadata), ``.features`` and splits."""

    def __init__(self, path: Path, td: TensorDict, meta: dict):
        self.path = path
        self.td = td
        self.meta = meta
        self.tasks: list[str] = meta["tasks"]
        self.features: dict[str, dict] = meta["features"]
        """Every row key (the episodes' features and the bookkeeping keys) -> {"shape": per row, "dtype"}."""
        self._episodes = [Episode(**e) for e in meta["episodes"]]
        # Per row: the first and last row of its episode (for windows and chunks).
        starts = torch.tensor([e.start for e in self._episodes], dtype=torch.int64)
        lengths = torch.tensor([e.length for e in self._episodes], dtype=torch.int64)
        episode = torch.as_tensor(td["episode"])  # (N,)
        self.episode_start = starts[episode]  # (N,) first row of each row's episode
        self.episode_end = (starts + lengths - 1)[episode]  # (N,) last row of each row's episode

    def __len__(self) -> int:
        return self.td.batch_size[0]

    def require(self, keys, purpose: str) -> None:
        """Raise ``DatasetError`` naming the ``keys`` this dataset lacks, which ``purpose`` needs."""
        missing = [k for k in keys if k not in self.features]
        if missing:
            have = sorted(k for k in self.features if k not in INDEX_KEYS)
            raise DatasetError(f"{self.path}: {purpose} needs the features {missing}, which this dataset lacks (it has "
                               f"{have}); collect or import data that records them")

    def episodes(self, task: str | None = None, split: str | None = None) -> list[Episode]:
        """Episodes of a task (or all) in a split (or all), in storage order.

        Splits, per task: ``"bc"``, the first ``bc_per_task`` successful episodes (the behaviour-
        cloning set); ``"heldout"``, the last ``heldout_per_task`` of the others (for evaluating
        reconstructions); ``"pretrain"``, all the rest.
        """
        if task is not None and task not in self.tasks:
            raise ValueError(f"task {task!r} is not in this dataset; it holds {self.tasks}")
        if split is not None and split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        chosen = []
        for name in [task] if task else self.tasks:
            mine = [e for e in self._episodes if e.task == name]
            bc = [e for e in mine if e.success][: self.meta["splits"]["bc_per_task"]]
            rest = [e for e in mine if e not in bc]
            n_held = min(self.meta["splits"]["heldout_per_task"], len(rest))
            parts = {"bc": bc, "pretrain": rest[: len(rest) - n_held], "heldout": rest[len(rest) - n_held :]}
            chosen += mine if split is None else parts[split]
        return sorted(chosen, key=lambda e: e.episode)

    def rows(self, task: str | None = None, split: str | None = None) -> torch.Tensor:
        """Row indices (int64) of the episodes ``episodes(task, split)`` returns."""
        ranges = [torch.arange(e.start, e.start + e.length) for e in self.episodes(task, split)]
        return torch.cat(ranges) if ranges else torch.zeros(0, dtype=torch.int64)


def open_dataset(path: str | Path, verify: str = "quick") -> Dataset:
    """Open a dataset folder, refusing it if it is incomplete or inconsistent.

    Args:
        path: the dataset folder.
        verify: ``"quick"`` checks files, sizes, keys, shapes, dtypes and the episode table against
            the rows; ``"full"`` also checks every file's SHA-256 against ``meta.json``.
    """
    path = Path(path)
    if verify not in ("quick", "full"):
        raise ValueError(f"verify must be 'quick' or 'full', got {verify!r}")
    if not path.is_dir():
        partial = unfinished(path)
        hint = f" ({partial[0].name} exists: an unfinished collection; rerun it to finish)" if partial else ""
        raise DatasetError(f"no dataset at {path}{hint}")
    try:
        meta = json.loads((path / "meta.json").read_text())
    except FileNotFoundError:
        raise DatasetError(f"{path}: meta.json is missing; this is not a complete vtrl dataset") from None
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path}/meta.json is not valid JSON ({e}); the dataset is corrupted") from None
    if meta.get("format_version") not in READS:
        raise DatasetError(f"{path}: format_version {meta.get('format_version')}, this vtrl reads {list(READS)}: "
                           "collect or import the data again with this vtrl")
    if meta["format_version"] == 1:
        meta["features"] = meta.pop("keys")
    n, features = meta["n_rows"], meta["features"]
    missing = sorted(set(INDEX_KEYS) - set(features))
    if missing:
        raise DatasetError(f"{path}/meta.json: the keys {missing} are missing from 'features'")
    row_keys = {}
    for key, spec in features.items():
        dtype = row_keys[key] = getattr(torch, spec["dtype"], None)
        if not isinstance(dtype, torch.dtype):
            raise DatasetError(f"{path}/meta.json: feature {key!r} has dtype {spec['dtype']!r}, not a torch dtype")
        file = path / "td" / f"{key}.memmap"
        if not file.is_file():
            raise DatasetError(f"{path}: {file.name} is missing (expected a memmap of {key})")
        expected = n * int(np.prod(spec["shape"], dtype=np.int64)) * torch.empty(0, dtype=dtype).element_size()
        if file.stat().st_size != expected:
            raise DatasetError(
                f"{path}: {file.name} holds {file.stat().st_size} bytes, meta.json says {n} rows of "
                f"{spec['shape']} {spec['dtype']} = {expected} bytes: truncated or overwritten"
            )
        if verify == "full" and (found := file_sha256(file)) != meta["checksums"][key]:
            raise DatasetError(f"{path}: {file.name} does not match its checksum in meta.json (sha256 expected "
                               f"{meta['checksums'][key][:16]}..., found {found[:16]}...): the data is corrupted; "
                               f"restore the dataset from a copy, or collect it again into a fresh --out")
    try:
        td = TensorDict.load_memmap(path / "td", allow_pickle=False)
    except Exception as e:  # tensordict raises several types for a damaged folder
        raise DatasetError(f"{path}/td cannot be loaded as a memory-mapped TensorDict: {e}") from e
    for key, dtype in row_keys.items():
        if key not in td.keys():
            raise DatasetError(f"{path}/td has no {key!r}")
        want = (n, *features[key]["shape"])
        if tuple(td[key].shape) != want or td[key].dtype != dtype:
            raise DatasetError(f"{path}: {key} is {tuple(td[key].shape)} {td[key].dtype}, expected {want} {dtype}")
    _check_episode_table(path, td, meta)
    return Dataset(path, td, meta)


def _check_episode_table(path: Path, td: TensorDict, meta: dict) -> None:
    episodes = meta["episodes"]
    if len(episodes) != meta["n_episodes"]:
        raise DatasetError(f"{path}: meta.json lists {len(episodes)} episodes but says n_episodes={meta['n_episodes']}")
    starts = np.array([e["start"] for e in episodes])
    lengths = np.array([e["length"] for e in episodes])
    if (lengths < 1).any() or starts[0] != 0 or (np.diff(starts) != lengths[:-1]).any() or lengths.sum() != meta["n_rows"]:
        raise DatasetError(f"{path}: the episode table does not tile the {meta['n_rows']} rows contiguously")
    episode = td["episode"].numpy()
    expected = np.repeat(np.arange(len(episodes)), lengths)
    if not np.array_equal(episode, expected):
        bad = int(np.argmax(episode != expected))
        raise DatasetError(f"{path}: row {bad} belongs to episode {episode[bad]}, the episode table says {expected[bad]}")
    if not td["is_first"].numpy()[starts].all() or int(td["is_first"].numpy().sum()) != len(episodes):
        raise DatasetError(f"{path}: is_first does not mark exactly the episodes' first rows")
    task_ids = td["task_id"].numpy()[starts]
    names = [meta["tasks"][i] if 0 <= i < len(meta["tasks"]) else None for i in task_ids]
    if names != [e["task"] for e in episodes]:
        raise DatasetError(f"{path}: task_id of the rows disagrees with the episode table")
