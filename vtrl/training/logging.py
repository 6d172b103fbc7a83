"""Metric loggers: TorchRL's CSV logger by default, TensorBoard when it is installed and asked for."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from torchrl.record.loggers import CSVLogger, Logger


def make_logger(kind: str, log_dir: str | Path, exp_name: str) -> Logger:
    """``kind``: ``"csv"`` or ``"tensorboard"`` (needs the ``tensorboard`` package)."""
    if kind == "csv":
        return CSVLogger(exp_name=exp_name, log_dir=str(log_dir))
    if kind == "tensorboard":
        if importlib.util.find_spec("tensorboard") is None:
            raise ImportError("the tensorboard logger needs the tensorboard package: pip install tensorboard")
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name=exp_name, log_dir=str(log_dir))
    raise ValueError(f"logger must be 'csv' or 'tensorboard', got {kind!r}")
