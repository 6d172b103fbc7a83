"""Build a dataset from external per-episode files (.npz or HDF5, see vtrl.data.convert).

    python -m recipes.import_episodes --src recordings/ --out data/real --tasks InsertHole
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vtrl.data import open_dataset
from vtrl.data.convert import import_episodes
from vtrl.training.cli import parse_args


@dataclass
class Args:
    """Which episode files to import, and the splits."""

    src: str
    """Folder of episode files."""
    out: str
    """Dataset folder to create."""
    tasks: list[str] | None = None
    """Task list (None: as found in the files)."""
    bc_per_task: int = 50
    """Size of the behaviour-cloning split per task."""
    heldout_per_task: int = 10
    """Size of the held-out split per task."""


def main(args: Args) -> Path:
    out = import_episodes(args.src, args.out, args.tasks, bc_per_task=args.bc_per_task, heldout_per_task=args.heldout_per_task)
    ds = open_dataset(out)
    print(f"dataset: {ds.path} ({len(ds)} steps, {ds.meta['n_episodes']} episodes of {ds.tasks})")
    return ds.path


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
