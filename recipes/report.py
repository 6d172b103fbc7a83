"""Write a Table-1 style report (Markdown, JSON, PNG) from evaluation result files.

    python -m recipes.report --results runs/eval/*.json --reference act-vision --out runs/report

Methods are named by each result file's ``method`` (``RunInfo.method``: the variant, with its RL tuning)
unless ``--label FILE=NAME`` renames one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vtrl.report import load_results, summarize, write_report
from vtrl.training.cli import parse_args


@dataclass
class Args:
    """Which result files to report on."""

    results: list[str]
    """Evaluation result files (recipes/evaluate.py)."""
    out: str
    """Report folder."""
    reference: str | None = None
    """Method the others are compared against, pairwise."""
    label: list[str] = field(default_factory=list)
    """FILE=NAME: the method name of a result file."""


def main(args: Args) -> Path:
    labels = dict(item.split("=", 1) for item in args.label)
    results = load_results(args.results)
    summary = summarize(results, lambda r: labels.get(r["file"], r["method"]), args.reference)
    path = write_report(summary, Path(args.out))
    print(f"report: {path}")
    return path


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
