"""Each task's blind ceiling and its expert's success: how much touch is worth to a scripted expert.

    python -m recipes.blind_ceiling                       # every task, seeds 0-99, both cores
    python -m recipes.blind_ceiling --tasks LiftBottle --episodes 20 --out runs/ceiling.json

For every task and seed it runs the full expert and its touch-blind variant
(``envs.make_expert(env, touch=False)``, which acts on its prior where the full expert acts on what it
feels), and optionally the full expert fed ``envs.blank_touch(obs)``. It prints a table of success
rates with 95 % Wilson intervals; ``--out`` writes the per-episode outcomes as JSON. The suite's
targets (issue "Task suite v1"): blind <= 35 %, full >= 95 %.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import envs
from encoders.atomic import write_atomic
from envs.registry import process_env
from vtrl.training.cli import ExpertArgs, parse_args
from vtrl.worker_process import worker_pool

EXPERTS = ("full", "blind", "fed-blank")


def expert_succeeds(task: str, seed: int, expert_kind: str, noise: float) -> bool:
    """Whether the task's expert (``expert_kind``: full, blind or fed-blank) succeeds from ``reset(seed)``."""
    env = process_env(task)
    expert = envs.make_expert(env, noise=noise, seed=seed, touch=expert_kind != "blind")
    act = (lambda obs: expert(envs.blank_touch(obs))) if expert_kind == "fed-blank" else expert
    return envs.run_episode(env, act, seed, reset=expert.reset).success


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class Args(ExpertArgs):
    """Which experts to run, on which seeds."""

    episodes: int = 100
    """Episodes per task and expert: seeds seed .. seed + episodes - 1."""
    experts: list[Literal[EXPERTS]] = field(default_factory=lambda: ["full", "blind"])
    """Experts to run: full, touch-blind, or full fed blank touch."""
    workers: int = os.cpu_count() or 1
    """Worker processes."""
    out: Path | None = None
    """JSON file of per-episode outcomes (None: print the table only)."""


def main(args: Args) -> dict:
    seeds = range(args.seed, args.seed + args.episodes)
    jobs = [(t, s, e) for t in args.tasks for e in args.experts for s in seeds]
    with worker_pool(args.workers) as pool:
        outcomes = list(pool.map(expert_succeeds, *zip(*jobs), [args.noise] * len(jobs), chunksize=8))
    results: dict = {t: {e: {} for e in args.experts} for t in args.tasks}
    for (task, seed, expert), ok in zip(jobs, outcomes):
        results[task][expert][seed] = ok

    print(f"| task | {' | '.join(args.experts)} |  (success %, 95 % interval, seeds {seeds[0]}-{seeds[-1]}, "
          f"noise {args.noise})")
    print("|---|" + "---|" * len(args.experts))
    for task in args.tasks:
        cells = []
        for expert in args.experts:
            k, n = sum(results[task][expert].values()), len(results[task][expert])
            lo, hi = wilson(k, n)
            cells.append(f"{100 * k / n:.0f} [{100 * lo:.0f}, {100 * hi:.0f}]")
        print(f"| {task} | {' | '.join(cells)} |")
    if args.out is not None:
        record = {"seeds": list(seeds), "noise": args.noise, "env_ids": {t: envs.TASKS[t].env_id for t in args.tasks},
                  "outcomes": results}
        write_atomic(args.out, json.dumps(record, indent=1))
    return results


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
