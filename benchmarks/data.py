"""Data layer throughput: collection with 2 workers against 1, sampler rates, bytes per step.

    python benchmarks/data.py [--episodes 8] [--task LiftBottle]

* Collection steps/s (expert episodes written to a published dataset) with ``--workers 1`` and
  ``2`` in the same run; the target is a ratio of at least 1.7 on 2 cores.
* Window sampling (L=5, stride 2, batch 64) and ACT chunk sampling (K=20, batch 64), in samples/s,
  on the collected dataset (memory-mapped, warm page cache).
* Bytes per stored step (all keys, 64x64 camera, 32x32 tactile).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import envs
from vtrl.data import ChunkLoader, CollectConfig, WindowLoader, collect, open_dataset


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="LiftBottle", choices=list(envs.TASKS))
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--batches", type=int, default=50)
    args = parser.parse_args(argv)
    root = Path(tempfile.mkdtemp())
    try:
        rates = {}
        for workers in (1, 2):
            cfg = CollectConfig(tasks=[args.task], episodes=args.episodes, out=str(root / f"w{workers}"),
                                workers=workers, bc_per_task=1, heldout_per_task=0)
            start = time.perf_counter()
            ds = open_dataset(collect(cfg, progress=False))
            rates[workers] = len(ds) / (time.perf_counter() - start)
        print("| measure | value |\n|---|---|")
        print(f"| collection, 1 worker | {rates[1]:,.0f} steps/s |")
        print(f"| collection, 2 workers | {rates[2]:,.0f} steps/s |")
        print(f"| ratio 2 : 1 workers | {rates[2] / rates[1]:.2f}x |")
        for name, loader, per in (
            ("windows L=5 s=2, batch 64", WindowLoader(ds, ds.rows(), 5, 2, 64), 64),
            ("ACT chunks K=20, batch 64", ChunkLoader(ds, ds.rows(), 20, 64), 64),
        ):
            next(loader)
            start = time.perf_counter()
            for _ in range(args.batches):
                next(loader)
            print(f"| {name} | {per * args.batches / (time.perf_counter() - start):,.0f} samples/s |")
        size = sum(f.stat().st_size for f in (ds.path / "td").glob("*.memmap"))
        print(f"| bytes per stored step | {size / len(ds):,.0f} B |")
    finally:
        shutil.rmtree(root)


if __name__ == "__main__":
    main()
