"""One episode in one ``.npz`` file: the staging format of collection and the import format.

An episode file holds, for T steps (one row per action taken):

| key | shape | dtype |
|---|---|---|
| ``rgb`` | (T, H, W, 3) | uint8 |
| ``tactile_left``, ``tactile_right`` | (T, h, w, 3) | uint8 |
| ``tactile_depth_left``, ``tactile_depth_right`` | (T, h, w) | float32 (mm) |
| ``tactile_shear_left``, ``tactile_shear_right`` | (T, h, w, 2) | float32 (mm, in-plane gel displacement) |
| ``proprio`` | (T, d) | float32 |
| ``action`` | (T, 7) | float32, the action chosen after observing row t (a scripted expert's before its execution noise) |
| ``success`` | (T,) | bool, the task's success after that action |
| ``task`` | () | str, the task's name (e.g. ``"InsertHole"``) |
| ``seed`` | () | int64, the reset seed (-1 if unknown, e.g. real-robot data) |
| ``hidden`` | () | str, JSON of the episode's hidden variables (optional; ``{}`` if absent) |

Files are read with ``allow_pickle=False``: object arrays are refused, nothing in a file is executed.
Real-robot recordings can be brought in by writing this format (see ``vtrl.data.convert``).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from encoders.atomic import write_atomic  # the standard library only: collection stays torch-free

#: Keys stored per step: dtype and trailing dimensions (None = any size).
STEPS = {
    "rgb": (np.uint8, (None, None, 3)),
    "tactile_left": (np.uint8, (None, None, 3)),
    "tactile_right": (np.uint8, (None, None, 3)),
    "tactile_depth_left": (np.float32, (None, None)),
    "tactile_depth_right": (np.float32, (None, None)),
    "tactile_shear_left": (np.float32, (None, None, 2)),
    "tactile_shear_right": (np.float32, (None, None, 2)),
    "proprio": (np.float32, (None,)),
    "action": (np.float32, (7,)),
    "success": (np.bool_, ()),
}
STEP_KEYS = {k: dtype for k, (dtype, _) in STEPS.items()}


class EpisodeFileError(ValueError):
    """An episode file is missing keys, has wrong shapes or dtypes, or cannot be read."""


def write_episode(
    path: str | Path, steps: dict[str, np.ndarray], task: str, seed: int, hidden: dict | None = None
) -> Path:
    """Write one episode atomically (a temporary file renamed into place).

    ``hidden``: the episode's hidden variables (name -> number), kept as JSON beside the arrays,
    never as an observation."""
    path = Path(path)
    validate_steps(steps, source=str(path))
    hidden = {} if hidden is None else {str(k): float(v) for k, v in hidden.items()}
    return write_atomic(path, lambda tmp: np.savez(
        tmp, task=np.array(task), seed=np.array(seed, np.int64), hidden=np.array(json.dumps(hidden, sort_keys=True)),
        **{k: steps[k] for k in STEP_KEYS},
    ))


def read_episode(path: str | Path) -> tuple[dict[str, np.ndarray], str, int, dict]:
    """(steps, task, seed, hidden) of an episode file; raises ``EpisodeFileError`` naming what is
    wrong. ``hidden`` is {} for files written without hidden variables."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = sorted((set(STEP_KEYS) | {"task", "seed"}) - set(f.files))
            if missing:
                raise EpisodeFileError(f"{path}: missing keys {missing}; an episode file needs {sorted(STEP_KEYS)}, task, seed")
            steps = {k: f[k] for k in STEP_KEYS}
            task, seed = str(f["task"]), int(f["seed"])
            hidden = json.loads(str(f["hidden"])) if "hidden" in f.files else {}
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as e:
        if isinstance(e, EpisodeFileError):
            raise
        raise EpisodeFileError(f"{path}: not a readable episode file ({e}); rewrite or delete it") from e
    validate_steps(steps, source=str(path))
    return steps, task, seed, hidden


def validate_steps(steps: dict[str, np.ndarray], source: str) -> int:
    """Check keys, dtypes, ranks and a common length; return the length T."""
    missing = sorted(set(STEP_KEYS) - set(steps))
    if missing:
        raise EpisodeFileError(f"{source}: missing keys {missing}")
    lengths = {k: len(steps[k]) for k in STEP_KEYS}
    if len(set(lengths.values())) != 1:
        raise EpisodeFileError(f"{source}: every key must have the same number of steps, found {lengths}")
    length = next(iter(lengths.values()))
    if length == 0:
        raise EpisodeFileError(f"{source}: an episode needs at least one step")
    for key, dtype in STEP_KEYS.items():
        arr = steps[key]
        if arr.dtype != dtype:
            raise EpisodeFileError(f"{source}: {key} must be {np.dtype(dtype)}, found {arr.dtype}")
        tail = STEPS[key][1]
        if arr.ndim != 1 + len(tail) or any(t is not None and t != s for t, s in zip(tail, arr.shape[1:])):
            want = "(T, " + ", ".join("*" if t is None else str(t) for t in tail) + ")"
            raise EpisodeFileError(f"{source}: {key} must have shape {want}, found {arr.shape}")
    for key in ("tactile_depth_left", "tactile_depth_right", "proprio", "action"):
        if not np.isfinite(steps[key]).all():
            raise EpisodeFileError(f"{source}: {key} holds NaN or infinite values")
    return length
