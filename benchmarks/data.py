"""Data layer throughput: collection with 2 workers against 1, sampler rates, bytes per step.

    python benchmarks/data.py [--episodes 8] [--task LiftBottle]

* Collection steps/s of the command ``python -m recipes.collect`` (interpreter start, workers,
  episodes, assembly and publishing of the dataset) with ``--workers 1`` and ``2`` in the same run;
  the target is a ratio of at least 1.7 on 2 cores.
* Window sampling (L=5, stride 2, batch 64) and ACT chunk sampling (K=20, batch 64), in samples/s,
  on the collected dataset (memory-mapped, warm page cache).
* Bytes per stored step (all keys, 64x64 camera, 32x32 tactile).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed

import envs
from envs.episode import record_expert_episode
from vtrl.data import ChunkLoader, WindowLoader, open_dataset
from vtrl.training.cli import parse_args

ROOT = Path(__file__).resolve().parents[1]


def steady_rate(task: str, episodes: int, workers: int) -> float:
    """Steps/s of the workers alone, from the first finished episode to the last (no start-up, no assembly)."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        futures = [pool.submit(record_expert_episode, task, seed, {}, 0.1) for seed in range(episodes)]
        first, steps = None, 0
        for future in as_completed(futures):
            if first is None:
                first = time.perf_counter()
            else:
                steps += len(future.result()[0]["action"])
        return steps / (time.perf_counter() - first)


@dataclass
class Args:
    """What to collect and sample."""

    task: Literal[tuple(envs.TASKS)] = "LiftBottle"
    """The task measured."""
    episodes: int = 8
    """Expert episodes collected with each worker count."""
    batches: int = 50
    """Batches drawn from each sampler."""


def main(args: Args):
    root = Path(tempfile.mkdtemp())
    try:
        rates = {}
        for workers in (1, 2):
            out = root / f"w{workers}"
            cmd = [sys.executable, "-m", "recipes.collect", "--tasks", args.task, "--episodes", str(args.episodes),
                   "--out", str(out), "--workers", str(workers), "--bc-per-task", "1", "--heldout-per-task", "0"]
            start = time.perf_counter()
            subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
            ds = open_dataset(out)
            rates[workers] = len(ds) / (time.perf_counter() - start)
        steady = {w: steady_rate(args.task, args.episodes, w) for w in (1, 2)}
        print("| measure | value |\n|---|---|")
        print(f"| collection, 1 worker | {rates[1]:,.0f} steps/s |")
        print(f"| collection, 2 workers | {rates[2]:,.0f} steps/s |")
        print(f"| ratio 2 : 1 workers, end to end | {rates[2] / rates[1]:.2f}x |")
        print(f"| episode generation in steady state, 1 / 2 workers | {steady[1]:,.0f} / {steady[2]:,.0f} steps/s |")
        print(f"| ratio 2 : 1 workers, steady state | {steady[2] / steady[1]:.2f}x |")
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
    main(parse_args(Args, description=__doc__))
