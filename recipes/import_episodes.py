"""Build a dataset from recordings made elsewhere: per-episode files (.npz or HDF5, vtrl.data.convert), a
LeRobotDataset v3.0 folder (vtrl.data.lerobot) or a robomimic HDF5 file (vtrl.data.robomimic).

    python -m recipes.import_episodes recordings/ --out data/real --tasks InsertHole
    python -m recipes.import_episodes --format lerobot my_lerobot_dataset/ --out data/lerobot
    python -m recipes.import_episodes --format robomimic lift/ph/image.hdf5 --out data/lift \\
        --keys agentview_image rgb actions action dones success
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import tyro

from vtrl.data import open_dataset
from vtrl.data.convert import import_episodes
from vtrl.training.cli import parse_args


@dataclass
class Args:
    """What to import, how its names map to vtrl's, and the splits."""

    src: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="SRC")]
    """The recordings: a folder of episode files, a LeRobotDataset folder or a robomimic file."""
    out: str
    """Dataset folder to create."""
    format: Literal["episodes", "lerobot", "robomimic"] = "episodes"
    """``episodes``: .npz or HDF5 files in vtrl's names; ``lerobot``: LeRobotDataset v3.0; ``robomimic``: its HDF5."""
    keys: dict[str, str] = field(default_factory=dict)
    """Key map, source name -> vtrl feature (pairs: ``--keys observation.images.top rgb``). lerobot: over the
    naming rule's defaults; robomimic: instead of ``vtrl.data.robomimic.DEFAULT_KEYS`` (empty: those)."""
    task: str | None = None
    """robomimic: the task's name (None: the file's env_name)."""
    assume_success: bool = False
    """lerobot: data without a success feature counts each episode a success at its last step."""
    tasks: list[str] | None = None
    """Task list (None: as found in the files)."""
    bc_per_task: int = 50
    """Size of the behaviour-cloning split per task."""
    heldout_per_task: int = 10
    """Size of the held-out split per task."""


def main(args: Args) -> Path:
    splits = {"bc_per_task": args.bc_per_task, "heldout_per_task": args.heldout_per_task}
    if args.format == "lerobot":
        from vtrl.data.lerobot import import_lerobot

        out = import_lerobot(args.src, args.out, args.keys, args.tasks, assume_success=args.assume_success, **splits)
    elif args.format == "robomimic":
        from vtrl.data.robomimic import import_robomimic

        out = import_robomimic(args.src, args.out, args.keys or None, args.task, args.tasks, **splits)
    else:
        out = import_episodes(args.src, args.out, args.tasks, **splits)
    ds = open_dataset(out)
    features = sorted(k for k in ds.features if k not in ("task_id", "episode", "step", "is_first", "is_last"))
    print(f"dataset: {ds.path} ({len(ds)} steps, {ds.meta['n_episodes']} episodes of {ds.tasks}; features {features})")
    if ds.meta["source"].get("left_out"):
        print(f"left out (no vtrl name; map them with --keys): {ds.meta['source']['left_out']}")
    return ds.path


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
