"""Evaluate a policy checkpoint on fixed initial conditions, on both cores.

    python -m recipes.evaluate --policy runs/bc_vision/checkpoint --episodes 100 --out runs/eval/vision.json

Writes the result file (the seeds and each episode's success, return and length) and, with
``--videos N``, rollout videos of the first N seeds (camera image beside both tactile images). Each of the
``--workers`` processes runs torch on ``--threads`` threads and the policy on ``--device``. It writes no
metrics, so it takes no ``--logger``.

``--n-action-steps`` and ``--temporal-ensembling`` choose how an ACT policy (BC, or an RL-tuned policy's base)
executes its action chunks, without retraining and without changing the checkpoint; the result file records
the execution (``execution``, and ``execution_override`` for the flags given).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vtrl.evaluation import EVAL_SEED_BASE, evaluate, write_result
from vtrl.report import summarize
from vtrl.training.cli import EvaluationArgs, parse_args, torch_device


@dataclass
class Args(EvaluationArgs):
    """What to evaluate, on which initial conditions."""

    policy: str
    """Policy checkpoint or run folder (recipes/bc.py, rl.py, sb3_baseline.py)."""
    out: str
    """Result JSON file (videos go to ``videos/`` beside it)."""
    task: str | None = None
    """The task (None: the task the policy was trained on)."""
    seed: int = EVAL_SEED_BASE
    """First seed of the fixed list."""
    videos: int = 0
    """Record videos of the first N episodes."""


def main(args: Args) -> Path:
    device = torch_device(args)  # --device cuda without a GPU: refused here, before the workers start
    out = Path(args.out)
    result = evaluate(args.policy, args.task, args.episodes, args.workers, args.videos, out.parent / "videos",
                      args.seed, threads=args.threads, device=str(device), amp=args.amp, tf32=args.tf32,
                      execution=args.execution())
    write_result(result, out)
    row = summarize([{**result, "file": str(out)}], lambda r: r["method"])["methods"][result["method"]]["tasks"][result["task"]]
    print(f"{result['method']} on {result['task']}: success {100 * row['rate']:.0f}% "
          f"[{100 * row['ci_low']:.0f}, {100 * row['ci_high']:.0f}] over {row['episodes']} episodes -> {out}")
    return out


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
