"""Collection throughput of ``vtrl.rl.collectors.make_collector``'s local backends, side by side.

The same work for each: LiftBottle at its default sensors (64 px camera, 32x32 touch), a linear tanh
policy on ``proprio``, 2 envs in all, each a ``make_rl_env`` (no encoder, no base policy: its
``InitTracker``, ``RewardSum`` and ``StepCounter``), ``--frames`` frames in batches of
``--frames-per-batch``, with a ``sync_weights`` after every batch as PPO does. Layouts: ``direct`` over
a ``ParallelEnv`` of 2 (envs in 2 worker processes, one IPC round trip per step) and over a
``SerialEnv`` of 2 (everything in one process: no parallelism); ``process`` and ``distributed`` with 2
collectors of a ``SerialEnv`` of 1 (each collector process steps its env itself; IPC once per batch).
Reported: construction time (``start``), frames/s after the first batch (which includes the first
resets), milliseconds per ``sync_weights`` and ``shutdown()`` time, each the best of ``--repeats`` runs
interleaved across layouts so that all see the same machine load.

    python benchmarks/collectors.py [--frames 2000] [--frames-per-batch 200] [--repeats 2] [--layouts ...]
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass, field
from typing import Literal

os.environ.setdefault("OMP_NUM_THREADS", "1")

import envs  # noqa: E402  (before torchrl: MUJOCO_GL)
import torch  # noqa: E402
from tensordict.nn import TensorDictModule  # noqa: E402
from torch import nn  # noqa: E402

from vtrl.rl.collectors import make_collector, sync_weights  # noqa: E402
from vtrl.rl.env import make_rl_env  # noqa: E402
from vtrl.training.cli import parse_args  # noqa: E402

TASK = "LiftBottle"
#: layout -> (backend, env factory, collectors): 2 envs in all for each.
LAYOUTS = {
    "direct, ParallelEnv of 2": ("direct", functools.partial(make_rl_env, TASK, None, 2), 1),
    "direct, SerialEnv of 2": ("direct", functools.partial(make_rl_env, TASK, None, 2, parallel=False), 1),
    "process, 2 x SerialEnv of 1": ("process", functools.partial(make_rl_env, TASK, None, 1, parallel=False), 2),
    "distributed, 2 x SerialEnv of 1": ("distributed", functools.partial(make_rl_env, TASK, None, 1, parallel=False),
                                        2),
}


def measure(layout: str, frames: int, frames_per_batch: int) -> dict[str, float]:
    """Start, steady frames/s, ms per weight sync and shutdown seconds of one collection run."""
    backend, create_env, num_collectors = LAYOUTS[layout]
    torch.manual_seed(0)
    policy = TensorDictModule(nn.Sequential(nn.Linear(envs.PROPRIO_DIM, 7), nn.Tanh()), in_keys=["proprio"],
                              out_keys=["action"])
    start = time.perf_counter()
    collector = make_collector(create_env, policy, frames_per_batch=frames_per_batch, total_frames=frames,
                               backend=backend, num_collectors=num_collectors, seed=0)
    built = time.perf_counter()
    sync_time, steady_frames, first_done = 0.0, 0, None
    for batch in collector:
        if first_done is None:
            first_done = time.perf_counter()
        else:
            steady_frames += batch.numel()
        with torch.no_grad():
            policy.module[0].bias.add_(1e-3)  # stands in for an optimizer step
        t = time.perf_counter()
        sync_weights(collector, policy)
        sync_time += time.perf_counter() - t
    collected = time.perf_counter()
    collector.shutdown()
    torch.set_num_threads(1)  # TorchRL's batched envs hand their threads back at close
    done = time.perf_counter()
    n_batches = frames // frames_per_batch
    return {"start": built - start, "fps": steady_frames / (collected - first_done),
            "sync_ms": 1e3 * sync_time / n_batches, "shutdown": done - collected}


@dataclass
class Args:
    """What to collect, in which layouts."""

    frames: int = 2000
    """Frames of each collection run."""
    frames_per_batch: int = 200
    """Frames of each batch over all envs."""
    repeats: int = 2
    """Runs per layout; the best of each figure is kept."""
    layouts: list[Literal[tuple(LAYOUTS)]] = field(default_factory=lambda: list(LAYOUTS))
    """Collector layouts to measure (``LAYOUTS``)."""


def main(args: Args) -> None:
    torch.set_num_threads(1)
    runs = {layout: [] for layout in args.layouts}
    for _ in range(args.repeats):
        for layout in args.layouts:
            runs[layout].append(measure(layout, args.frames, args.frames_per_batch))
    print(f"{TASK}, 64 px, 32x32 touch, 2 envs, {args.frames} frames in batches of {args.frames_per_batch}, "
          f"best of {args.repeats}, {os.cpu_count()} CPUs\n")
    print("| layout | start (s) | frames/s | sync_weights (ms) | shutdown (s) |")
    print("|---|---|---|---|---|")
    for layout, rs in runs.items():
        best = {k: (max if k == "fps" else min)(r[k] for r in rs) for k in rs[0]}
        print(f"| {layout} | {best['start']:.1f} | {best['fps']:,.0f} | {best['sync_ms']:.1f} | "
              f"{best['shutdown']:.1f} |")


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
