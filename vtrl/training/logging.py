"""Metric loggers: TorchRL's (``torchrl.record.loggers.get_logger``), chosen with ``--logger``.

    logger = make_logger("tensorboard", out / "logs", "bc_act-vt-muse")
    logger.log_scalar("train/l1_loss", 0.12, step=10)

``csv`` writes ``<log_dir>/<exp_name>/scalars/<key>.csv`` (no extra package); ``tensorboard`` event files
under ``<log_dir>/<exp_name>/`` (``pip install -e '.[tensorboard]'``); ``wandb`` an offline W&B run under
``<log_dir>/wandb/`` (``pip install -e '.[wandb]'``; nothing is sent: upload it later with ``wandb sync``).
SB3 logs through its own ``Logger``; ``SB3LoggerOutput`` forwards its scalars to one of these. ``EpisodeLog`` is
the RL runs' ``episodes.csv``, one row per finished training episode.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import numbers
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import get_args

from stable_baselines3.common.logger import KVWriter
from torchrl.record.loggers import Logger, get_logger

from encoders.atomic import write_atomic
from vtrl.training.cli import LoggerKind

#: The package each logger needs beyond vtrl's dependencies.
PACKAGES = {"tensorboard": "tensorboard", "wandb": "wandb"}
#: The W&B project of the runs (offline: the name they are synced under).
WANDB_PROJECT = "vtrl"


def make_logger(kind: str, log_dir: str | Path, exp_name: str) -> Logger:
    """TorchRL's logger of ``kind`` (``LoggerKind``) writing under ``log_dir``; W&B offline only."""
    if kind not in get_args(LoggerKind):
        raise ValueError(f"logger: expected one of {get_args(LoggerKind)}, found {kind!r}")
    package = PACKAGES.get(kind)
    if package is not None and importlib.util.find_spec(package) is None:
        raise ImportError(f"--logger {kind} needs the {package} package, which is not installed: "
                          f"pip install -e '.[{kind}]' (or pip install {package}), or pass --logger csv")
    kwargs = {"wandb_kwargs": {"offline": True, "project": WANDB_PROJECT}} if kind == "wandb" else {}
    return get_logger(kind, str(log_dir), exp_name, **kwargs)


class SB3LoggerOutput(KVWriter):
    """An output format of SB3's ``Logger`` that forwards each numeric value (``rollout/ep_rew_mean``,
    ``train/loss``, ...) to a TorchRL ``logger`` at SB3's step (its ``num_timesteps``)."""

    def __init__(self, logger: Logger):
        self.logger = logger

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        for key, value in key_values.items():
            if isinstance(value, numbers.Real) and not isinstance(value, bool):
                self.logger.log_scalar(key, float(value), step=step)

    def close(self) -> None:
        self.logger.close()  # flushes and closes TensorBoard's writer, finishes the W&B run


class EpisodeLog:
    """``path`` (``episodes.csv``): one row per finished training episode, its first column the run's frames so far,
    appended and flushed by ``write``. Opened by a run resumed at ``frames``, it first drops the rows logged after
    ``frames``: a killed run logs episodes beyond its last checkpoint, and the resumed run plays those frames again."""

    def __init__(self, path: Path, columns: Sequence[str], frames: int = 0):
        rows = []
        if path.exists():
            with path.open(newline="") as f:
                rows = list(csv.reader(f))
            kept = rows[:1] + [r for r in rows[1:] if int(r[0]) <= frames]
            if len(kept) < len(rows):
                text = io.StringIO(newline="")
                csv.writer(text).writerows(kept)
                write_atomic(path, text.getvalue())
        self.file = path.open("a", newline="")
        self.writer = csv.writer(self.file)
        if not rows:
            self.writer.writerow(columns)

    def write(self, rows: Iterable[Sequence]) -> None:
        self.writer.writerows(rows)
        self.file.flush()

    def close(self) -> None:
        self.file.close()
