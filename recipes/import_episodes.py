"""Build a dataset from external per-episode files (.npz or HDF5, see vtrl.data.convert).

    python -m recipes.import_episodes --src recordings/ --out data/real --tasks InsertHole
"""

from __future__ import annotations

import argparse

from vtrl.data import open_dataset
from vtrl.data.convert import import_episodes


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--src", required=True, help="folder of episode files")
    parser.add_argument("--out", required=True, help="dataset folder to create")
    parser.add_argument("--tasks", nargs="+", default=None, help="task list (default: as found in the files)")
    parser.add_argument("--bc-per-task", type=int, default=50)
    parser.add_argument("--heldout-per-task", type=int, default=10)
    args = parser.parse_args(argv)
    out = import_episodes(args.src, args.out, args.tasks, bc_per_task=args.bc_per_task, heldout_per_task=args.heldout_per_task)
    ds = open_dataset(out)
    print(f"dataset: {ds.path} ({len(ds)} steps, {ds.meta['n_episodes']} episodes of {ds.tasks})")
    return ds.path


if __name__ == "__main__":
    main()
