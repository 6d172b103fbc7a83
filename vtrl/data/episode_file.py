"""One episode in one ``.npz`` file: the staging format of collection and the import format.

An episode file holds, for T steps (one row per action taken), the features it has of this vocabulary
(``FEATURES``; only ``action`` and ``success`` are required, so a dataset may lack depth or shear, or add
a camera):

| key | shape | dtype |
|---|---|---|
| ``rgb`` | (T, H, W, 3) | uint8, the scene camera |
| ``rgb_<name>`` | (T, H, W, 3) | uint8, a further camera (e.g. ``rgb_wrist``) |
| ``tactile_left``, ``tactile_right`` | (T, h, w, 3) | uint8 |
| ``tactile_depth_left``, ``tactile_depth_right`` | (T, h, w) | float32 (mm) |
| ``tactile_shear_left``, ``tactile_shear_right`` | (T, h, w, 2) | float32 (mm, in-plane gel displacement) |
| ``proprio`` | (T, d) | float32 |
| ``action`` | (T, A) | float32, the action chosen after observing row t (a scripted expert's before its execution noise); the suite's tasks take A = 7, joint-space data any A |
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
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from encoders.atomic import write_atomic  # the standard library only: collection stays torch-free

#: The features a step may carry: dtype and trailing dimensions (None = any size).
FEATURES = {
    "rgb": (np.uint8, (None, None, 3)),
    "tactile_left": (np.uint8, (None, None, 3)),
    "tactile_right": (np.uint8, (None, None, 3)),
    "tactile_depth_left": (np.float32, (None, None)),
    "tactile_depth_right": (np.float32, (None, None)),
    "tactile_shear_left": (np.float32, (None, None, 2)),
    "tactile_shear_right": (np.float32, (None, None, 2)),
    "proprio": (np.float32, (None,)),
    "action": (np.float32, (None,)),
    "success": (np.bool_, ()),
}
#: Further cameras: ``rgb_<name>``, uint8 (T, H, W, 3), as ``rgb``.
CAMERA_PREFIX = "rgb_"
#: The features every episode has.
REQUIRED = ("action", "success")
#: Episode-file entries that are not per-step features.
EPISODE_FIELDS = ("task", "seed", "hidden")


def feature_spec(key: str) -> tuple[type, tuple]:
    """(dtype, trailing dimensions) of a feature key; ``EpisodeFileError`` for a key outside the vocabulary."""
    if key in FEATURES:
        return FEATURES[key]
    if key.startswith(CAMERA_PREFIX) and len(key) > len(CAMERA_PREFIX):
        return FEATURES["rgb"]
    raise EpisodeFileError(f"{key!r} is not a feature; expected one of {sorted(FEATURES)} or a camera "
                           f"{CAMERA_PREFIX}<name>: rename it (the importers take a key map)")


def is_image(key: str) -> bool:
    """Whether a feature is a uint8 (H, W, 3) image (the cameras and the tactile images)."""
    return feature_spec(key) == FEATURES["rgb"]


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
        **steps,
    ))


def read_episode(path: str | Path) -> tuple[dict[str, np.ndarray], str, int, dict]:
    """(steps, task, seed, hidden) of an episode file; raises ``EpisodeFileError`` naming what is
    wrong. ``hidden`` is {} for files written without hidden variables."""
    path = Path(path)
    with _opened(path) as f:
        missing = sorted((set(REQUIRED) | {"task", "seed"}) - set(f.files))
        if missing:
            raise EpisodeFileError(f"{path}: missing keys {missing}; an episode file needs {list(REQUIRED)}, task, seed")
        steps = {k: f[k] for k in f.files if k not in EPISODE_FIELDS}
        task, seed = str(f["task"]), int(f["seed"])
        hidden = json.loads(str(f["hidden"])) if "hidden" in f.files else {}
    validate_steps(steps, source=str(path))
    return steps, task, seed, hidden


def episode_length(path: str | Path) -> int:
    """T, the rows of an episode file, from its ``action`` alone (cheap); errors as ``read_episode``'s."""
    with _opened(Path(path)) as f:
        if "action" not in f.files:
            raise EpisodeFileError(f"{path}: missing keys ['action']; an episode file needs {list(REQUIRED)}, task, seed")
        return len(f["action"])


@contextmanager
def _opened(path: Path):
    """The file's ``NpzFile`` (no pickle); unreadable files and object arrays raise ``EpisodeFileError``."""
    try:
        with np.load(path, allow_pickle=False) as f:
            yield f
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as e:
        if isinstance(e, EpisodeFileError):
            raise
        raise EpisodeFileError(f"{path}: not a readable episode file ({e}); rewrite or delete it (object arrays are "
                               f"refused: store numbers as numeric arrays)") from e


def validate_steps(steps: dict[str, np.ndarray], source: str) -> int:
    """Check keys (the required ones present, every one in the vocabulary), dtypes, ranks, finite
    values and a common length; return the length T."""
    missing = sorted(set(REQUIRED) - set(steps))
    if missing:
        raise EpisodeFileError(f"{source}: missing keys {missing}")
    specs = {}
    for key in steps:
        try:
            specs[key] = feature_spec(key)
        except EpisodeFileError as e:
            raise EpisodeFileError(f"{source}: {e}") from None
    lengths = {k: len(v) for k, v in steps.items()}
    if len(set(lengths.values())) != 1:
        raise EpisodeFileError(f"{source}: every key must have the same number of steps, found {lengths}")
    length = next(iter(lengths.values()))
    if length == 0:
        raise EpisodeFileError(f"{source}: an episode needs at least one step")
    for key, (dtype, tail) in specs.items():
        arr = steps[key]
        if arr.dtype != dtype:
            raise EpisodeFileError(f"{source}: {key} must be {np.dtype(dtype)}, found {arr.dtype}")
        if arr.ndim != 1 + len(tail) or any(t is not None and t != s for t, s in zip(tail, arr.shape[1:])):
            want = "(T, " + ", ".join("*" if t is None else str(t) for t in tail) + ")"
            raise EpisodeFileError(f"{source}: {key} must have shape {want}, found {arr.shape}")
        if dtype == np.float32 and not np.isfinite(arr).all():
            raise EpisodeFileError(f"{source}: {key} holds NaN or infinite values")
    return length
