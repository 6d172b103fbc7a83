"""Write a Table-1 style report (Markdown, JSON, PNG) from evaluation result files.

    python -m recipes.report --results runs/eval/*.json --reference act-vision --out runs/report

Methods are named by their policy variant unless ``--label FILE=NAME`` renames one.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vtrl.report import load_results, summarize, write_report


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", nargs="+", required=True)
    parser.add_argument("--reference", default=None, help="method the others are compared against, pairwise")
    parser.add_argument("--label", nargs="*", default=[], help="FILE=NAME: the method name of a result file")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    labels = dict(item.split("=", 1) for item in args.label)
    results = load_results(args.results)
    summary = summarize(results, lambda r: labels.get(r["file"], r["policy"]), args.reference)
    path = write_report(summary, Path(args.out))
    print(f"report: {path}")
    return path


if __name__ == "__main__":
    main()
