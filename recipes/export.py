"""Write a vtrl dataset in a format other tools read: LeRobotDataset v3.0 (vtrl.data.lerobot).

    python -m recipes.export --format lerobot --data data/demos --out exports/demos_lerobot
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from vtrl.data.lerobot import VideoSettings, export_lerobot
from vtrl.training.cli import parse_args


@dataclass
class Args:
    """Which dataset to export, where, and how its images are encoded."""

    data: str
    """The vtrl dataset folder."""
    out: str
    """The folder to create."""
    format: Literal["lerobot"] = "lerobot"
    """``lerobot``: LeRobotDataset v3.0 (parquet rows, H.264 videos of the images)."""
    fps: float | None = None
    """Steps per second (None: the collection's control_hz, else 20)."""
    video: VideoSettings = VideoSettings()
    """How images are encoded."""


def main(args: Args) -> Path:
    out = export_lerobot(args.data, args.out, args.fps, args.video)
    print(f"exported {args.data} -> {out} (LeRobotDataset v3.0)")
    return out


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
