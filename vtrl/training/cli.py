"""Every recipe's command line, generated from its typed ``Args`` dataclass (tyro).

Each field is a flag, its docstring the help text. ``--preset NAME`` (a field of ``Args``) loads
``recipes/configs/NAME.toml`` (or a path) into the defaults first, so that ``--help`` shows the values
the preset gives and any flag overrides them. Fields without a default are required flags.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Literal, TypeVar

import tyro

import envs
from encoders.presets import load_preset

T = TypeVar("T")


def _preset_name(cls, argv: Sequence[str]) -> str | None:
    """The ``--preset`` value on the command line, else the ``preset`` field's default (None if ``cls`` has none)."""
    for i, arg in enumerate(argv):
        if arg == "--preset" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--preset="):
            return arg.split("=", 1)[1]
    field = {f.name: f for f in dataclasses.fields(cls)}.get("preset")
    return None if field is None or field.default is dataclasses.MISSING else field.default


def parse_args(cls: type[T], argv: Sequence[str] | None = None, description: str | None = None) -> T:
    """An instance of the ``Args`` dataclass ``cls`` from ``argv`` (default: ``sys.argv[1:]``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    preset = _preset_name(cls, argv)
    required = {f.name: tyro.MISSING for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    default = load_preset(cls, preset, base=required) if preset else None  # None: the field defaults
    return tyro.cli(cls, args=argv, default=default, description=description)


@dataclasses.dataclass(kw_only=True)
class TorchArgs:
    """The settings of every recipe that trains: torch threads, device and logger (a base of its ``Args``)."""

    threads: int | None = None
    """torch threads (None: torch's default; pretraining under torchrun: cores / processes)."""
    device: Literal["cpu", "cuda"] = "cpu"
    """Where the model trains."""
    logger: Literal["csv", "tensorboard"] = "csv"
    """Metrics logger, writing under ``<out>/logs/``."""


def torch_device(args: TorchArgs):
    """Set ``args.threads`` (when given) and return ``args.device`` (a ``torch.device``), checked to exist."""
    import torch  # here: the collection and expert workers that import this module stay torch-free

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: expected a CUDA device, found none (torch.cuda.is_available() is False): "
                         "pass --device cpu or run on a machine with a GPU")
    return torch.device(args.device)


@dataclasses.dataclass(kw_only=True)
class ExpertArgs:
    """The settings of every recipe that runs the scripted experts (a base of its ``Args``)."""

    tasks: list[Literal[tuple(envs.TASKS)]] = dataclasses.field(default_factory=lambda: list(envs.TASKS))
    """Tasks to run."""
    seed: int = 0
    """First seed; episode i of a task uses seed + i."""
    noise: float = 0.1
    """Expert action noise (the collection default)."""
