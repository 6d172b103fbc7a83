"""Collect scripted-expert demonstrations into a dataset (both cores, resumable).

    python -m recipes.collect --tasks LiftBottle InsertHole --episodes 50 --out data/demos

Interrupted, the same command resumes where it stopped (finished episodes are kept in
``<out>.staging/``); the dataset appears at ``--out`` only when complete.
"""

from __future__ import annotations

from pathlib import Path

import vtrl.data as data  # its names load on first use: the workers that re-import this module stay light
from vtrl.run_lock import locks_out
from vtrl.training.cli import parse_args

Args = data.CollectConfig  # (its fields are the flags)


@locks_out
def main(args: Args) -> Path:
    ds = data.open_dataset(data.collect(args))
    print(f"dataset: {ds.path} ({len(ds)} steps, {ds.meta['n_episodes']} episodes; expert failures {ds.meta['failures']})")
    return ds.path


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
