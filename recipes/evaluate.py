"""Evaluate a policy checkpoint on fixed initial conditions, on both cores.

    python -m recipes.evaluate --policy runs/bc_vision/checkpoint --episodes 100 --out runs/eval/vision.json

Writes the result file (the seeds and each episode's success, return and length) and, with
``--videos N``, rollout videos of the first N seeds (camera image beside both tactile images).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vtrl.evaluation import EVAL_SEED_BASE, evaluate, write_result
from vtrl.report import summarize


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True,
                        help="policy checkpoint or run folder (recipes/bc.py, rl.py, sb3_baseline.py)")
    parser.add_argument("--task", default=None, help="default: the task the policy was trained on")
    parser.add_argument("--episodes", type=int, default=100, help="initial conditions (the paper: 100 per task)")
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE, help="first seed of the fixed list")
    parser.add_argument("--out", required=True, help="result JSON file")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--videos", type=int, default=0, help="record videos of the first N episodes")
    args = parser.parse_args(argv)
    out = Path(args.out)
    result = evaluate(args.policy, args.task, args.episodes, args.workers, args.videos, out.parent / "videos", args.seed_base)
    write_result(result, out)
    row = summarize([{**result, "file": str(out)}], lambda r: r["policy"])["methods"][result["policy"]]["tasks"][result["task"]]
    print(f"{result['policy']} on {result['task']}: success {100 * row['rate']:.0f}% "
          f"[{100 * row['ci_low']:.0f}, {100 * row['ci_high']:.0f}] over {row['episodes']} episodes -> {out}")
    return out


if __name__ == "__main__":
    main()
