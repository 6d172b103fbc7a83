"""Each task's blind ceiling and its expert's success: how much touch is worth to a scripted expert.

    python -m recipes.blind_ceiling                       # every task, seeds 0-99, both cores
    python -m recipes.blind_ceiling --tasks LiftBottle --seeds 20 --out runs/ceiling.json

For every task and seed it runs the full expert and its touch-blind variant
(``envs.make_expert(env, touch=False)``, which acts on its prior where the full expert acts on what it
feels), and optionally the full expert fed ``envs.blank_touch(obs)``. It prints a table of success
rates with 95 % Wilson intervals; ``--out`` writes the per-episode outcomes as JSON. The suite's
targets (issue "Task suite v1"): blind <= 35 %, full >= 95 %.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from encoders.atomic import write_atomic  # the standard library only: the workers stay light

VARIANTS = ("full", "blind", "fed-blank")


def expert_succeeds(task: str, seed: int, variant: str, noise: float) -> bool:
    """Whether the task's expert (``variant``: full, blind or fed-blank) succeeds from ``reset(seed)``."""
    import envs
    from envs.registry import process_env

    env = process_env(task)
    expert = envs.make_expert(env, noise=noise, seed=seed, touch=variant != "blind")
    act = (lambda obs: expert(envs.blank_touch(obs))) if variant == "fed-blank" else expert
    return envs.run_episode(env, act, seed, reset=expert.reset).success


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def main(argv=None) -> dict:
    import envs

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(envs.TASKS), choices=list(envs.TASKS))
    parser.add_argument("--seeds", type=int, default=100, help="seeds 0 .. N-1")
    parser.add_argument("--noise", type=float, default=0.1, help="expert action noise (the collection default)")
    parser.add_argument("--variants", nargs="+", default=["full", "blind"], choices=VARIANTS)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=None, help="JSON file of per-episode outcomes")
    args = parser.parse_args(argv)

    jobs = [(t, s, v) for t in args.tasks for v in args.variants for s in range(args.seeds)]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=ctx) as pool:
        outcomes = list(pool.map(expert_succeeds, *zip(*jobs), [args.noise] * len(jobs), chunksize=8))
    results: dict = {t: {v: {} for v in args.variants} for t in args.tasks}
    for (task, seed, variant), ok in zip(jobs, outcomes):
        results[task][variant][seed] = ok

    print(f"| task | {' | '.join(args.variants)} |  (success %, 95 % interval, seeds 0-{args.seeds - 1}, noise {args.noise})")
    print("|---|" + "---|" * len(args.variants))
    for task in args.tasks:
        cells = []
        for variant in args.variants:
            k, n = sum(results[task][variant].values()), len(results[task][variant])
            lo, hi = wilson(k, n)
            cells.append(f"{100 * k / n:.0f} [{100 * lo:.0f}, {100 * hi:.0f}]")
        print(f"| {task} | {' | '.join(cells)} |")
    if args.out is not None:
        record = {"seeds": args.seeds, "noise": args.noise, "env_ids": {t: envs.TASKS[t][0] for t in args.tasks},
                  "outcomes": results}
        write_atomic(args.out, json.dumps(record, indent=1))
    return results


if __name__ == "__main__":
    main()
