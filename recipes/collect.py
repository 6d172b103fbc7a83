"""Collect scripted-expert demonstrations into a dataset (both cores, resumable).

    python -m recipes.collect --tasks LiftBottle InsertHole --episodes 50 --out data/demos

Interrupted, the same command resumes where it stopped (finished episodes are kept in
``<out>.staging/``); the dataset appears at ``--out`` only when complete.
"""

from __future__ import annotations

import argparse

import envs
import vtrl.data as data  # its names load on first use: the workers that re-import this module stay light


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(envs.TASKS), choices=list(envs.TASKS))
    parser.add_argument("--episodes", type=int, required=True, help="episodes per task in the dataset")
    parser.add_argument("--out", required=True, help="dataset folder to create")
    parser.add_argument("--seed-start", type=int, default=0, help="first reset seed")
    parser.add_argument("--max-seeds", type=int, default=None, help="seeds tried per task at most")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--tactile-size", type=int, nargs=2, default=envs.EnvConfig.tactile_shape,
                        metavar=("ROWS", "COLS"), help="tactile image size (default: the suite's)")
    parser.add_argument("--noise", type=float, default=0.1, help="expert action noise")
    parser.add_argument("--keep-failures", action="store_true", help="keep failed episodes (always counted)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--bc-per-task", type=int, default=50, help="size of the behaviour-cloning split")
    parser.add_argument("--heldout-per-task", type=int, default=10, help="size of the held-out split")
    args = parser.parse_args(argv)

    cfg = data.CollectConfig(
        tasks=args.tasks, episodes=args.episodes, out=args.out, seed_start=args.seed_start, max_seeds=args.max_seeds,
        image_size=args.image_size, tactile_shape=tuple(args.tactile_size), noise=args.noise,
        keep_failures=args.keep_failures, workers=args.workers, bc_per_task=args.bc_per_task,
        heldout_per_task=args.heldout_per_task,
    )
    ds = data.open_dataset(data.collect(cfg))
    print(f"dataset: {ds.path} ({len(ds)} steps, {ds.meta['n_episodes']} episodes; expert failures {ds.meta['failures']})")
    return ds.path


if __name__ == "__main__":
    main()
