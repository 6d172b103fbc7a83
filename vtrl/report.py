"""Reports laid out as the paper's Table 1, computed only from per-episode result files.

Rows are methods, columns are tasks (in the order the results first name them: the job's, as the paper's)
and their average, and, when a report spans tasks of both of the paper's tables, each table's own average
(``PAPER_GROUPS``: Table 1's four UniVTAC tasks, without InsertHDMI too, and Table 2's four real-robot tasks);
a cell is the success rate in percent with its bootstrap 95 % interval (TorchRL's
``bootstrap_estimate`` over the episodes). Against a reference method, each other method gets per task the
paired difference of success (TorchRL's ``paired_comparison`` on the same seeds) and the probability of
improvement. Results of one task must share their seed list, or the comparison is refused.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import torch
from matplotlib.figure import Figure
from torchrl.collectors import bootstrap_estimate, paired_comparison

from encoders.atomic import write_atomic

RESAMPLES, CONFIDENCE, STAT_SEED = 2000, 0.95, 0

#: The paper's averages over task groups: its Table 1 (UniVTAC: "Avg." and "w/o IHD") and Table 2 (real robot).
PAPER_GROUPS = {
    "UniVTAC avg": ("LiftBottle", "PullOutKey", "InsertHole", "InsertHDMI"),
    "UniVTAC w/o IHD": ("LiftBottle", "PullOutKey", "InsertHole"),
    "real-robot avg": ("InsertTube", "WipeBoard", "PullOutDrawer", "PressToaster"),
}


def read_record(path: str | Path, what: str, redo: str) -> dict:
    """The JSON record at ``path``; a corrupted file is refused naming ``what`` it should hold and how to ``redo`` it."""
    try:
        return json.loads(Path(path).read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path} is corrupted (expected {what} in JSON, found invalid JSON: {err}); delete it and "
                         f"{redo}") from None


def load_results(paths: list[str | Path]) -> list[dict]:
    """Result records (``vtrl.evaluation.evaluate``) from JSON files, each tagged with its file."""
    results = []
    for path in paths:
        record = read_record(path, "an evaluation result", "evaluate again")
        if "policy" in record and "method" not in record:
            raise ValueError(f"{path}: expected the method's name under the key 'method', found it under 'policy' "
                             "(the format before the rename): rename that key to 'method', or evaluate again")
        missing = {"task", "method", "seeds", "episodes"} - set(record)
        if missing:
            raise ValueError(f"{path} is not an evaluation result (missing {sorted(missing)})")
        if [e["seed"] for e in record["episodes"]] != record["seeds"]:
            raise ValueError(f"{path}: its episodes do not follow its seed list")
        record["file"] = str(path)
        results.append(record)
    return results


def interval(values: torch.Tensor) -> dict:
    """Mean of ``values`` with its bootstrap interval: ``{"rate", "ci_low", "ci_high"}`` (fixed resampling seed)."""
    g = torch.Generator().manual_seed(STAT_SEED)
    est = bootstrap_estimate(values, statistic="mean", confidence=CONFIDENCE, num_resamples=RESAMPLES, generator=g)
    return {"rate": float(est["estimate"]), "ci_low": float(est["ci_low"]), "ci_high": float(est["ci_high"])}


def summarize(results: list[dict], method_of, reference: str | None = None) -> dict:
    """Per method and task: success rate and interval; the average over tasks; paired comparisons.

    Args:
        results: records from :func:`load_results`.
        method_of: record -> method name (e.g. its ``method``, or a label).
        reference: the method every other one is compared against, pairwise per task.
    """
    table: dict = defaultdict(dict)
    successes: dict = {}  # (method, task) -> (N,) per-episode success
    seeds_of_task: dict = {}
    for record in results:
        method, task = method_of(record), record["task"]
        if task in table[method]:
            raise ValueError(f"two results for {method} on {task}: {table[method][task]['file']} and {record['file']}; "
                             "pass one result file per method and task")
        seeds = seeds_of_task.setdefault(task, record["seeds"])
        if seeds != record["seeds"]:
            raise ValueError(f"{record['file']} was evaluated on other initial conditions than the other {task} "
                             "results: evaluate every method on the same seeds")
        successes[method, task] = torch.tensor([float(e["success"]) for e in record["episodes"]])
        table[method][task] = {**interval(successes[method, task]), "episodes": len(seeds), "file": record["file"]}
    tasks = list(seeds_of_task)  # the order of the results (the job's task list), not the alphabet's
    # A group's column only where the report holds all of its tasks and others besides (else it is the average).
    groups = {name: list(members) for name, members in PAPER_GROUPS.items()
              if set(members) <= set(tasks) and set(members) != set(tasks)}
    summary = {"tasks": tasks, "groups": groups, "methods": {}, "comparisons": {}}

    def average(method: str, cells: dict, over: list[str]) -> dict | None:
        """The mean of the task rates over ``over``, its interval from resampling the seed index, tasks jointly."""
        if not all(t in cells for t in over) or len({cells[t]["episodes"] for t in over}) != 1:
            return None
        return interval(torch.stack([successes[method, t] for t in over]).mean(0))  # (T, N) -> (N,)

    for method, cells in table.items():
        summary["methods"][method] = {"tasks": cells, "average": average(method, cells, tasks),
                                      "groups": {name: average(method, cells, over) for name, over in groups.items()}}
    if reference is not None:
        if reference not in table:
            raise ValueError(f"reference method {reference!r} has no results; methods: {sorted(table)}: pass one of "
                             "them as the reference")
        for method in [m for m in table if m != reference]:
            comp = {}
            for task in tasks:
                if task in table[method] and task in table[reference]:
                    g = torch.Generator().manual_seed(STAT_SEED)
                    pc = paired_comparison(successes[method, task], successes[reference, task], statistic="mean",
                                           confidence=CONFIDENCE, num_resamples=RESAMPLES, generator=g)
                    comp[task] = {k: float(pc[k]) for k in ("estimate", "ci_low", "ci_high", "probability_of_improvement")}
            summary["comparisons"][f"{method} vs {reference}"] = comp
    return summary


def _cell(c: dict | None) -> str:
    if c is None:
        return "–"
    return f"{100 * c['rate']:.0f} [{100 * c['ci_low']:.0f}, {100 * c['ci_high']:.0f}]"


def write_report(summary: dict, out: str | Path, title: str = "Success rate (%)", notes: str = "") -> Path:
    """``report.md``, ``results.json`` and ``success.png`` in ``out``; returns the Markdown file."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = summary["tasks"]
    lines = [f"# {title}", "", "Success rate in percent, [95 % bootstrap interval], from the per-episode result files.", ""]
    groups = list(summary["groups"])
    lines.append("| method | " + " | ".join([*tasks, *groups]) + " | avg |")
    lines.append("|---|" + "---|" * (len(tasks) + len(groups) + 1))
    for method, row in summary["methods"].items():
        cells = [row["tasks"].get(t) for t in tasks] + [row["groups"][g] for g in groups] + [row["average"]]
        lines.append(f"| {method} | " + " | ".join(_cell(c) for c in cells) + " |")
    if summary["comparisons"]:
        lines += ["", "## Paired comparisons (same initial conditions)", "",
                  "Difference in success rate (percentage points) [95 % interval]; P(improvement) counts ties as half.", "",
                  "| comparison | task | difference | P(improvement) |", "|---|---|---|---|"]
        for name, per_task in summary["comparisons"].items():
            for task, c in per_task.items():
                lines.append(f"| {name} | {task} | {100 * c['estimate']:+.0f} [{100 * c['ci_low']:+.0f}, {100 * c['ci_high']:+.0f}] "
                             f"| {c['probability_of_improvement']:.2f} |")
    if notes:
        lines += ["", notes]
    lines += ["", "![success rates](success.png)", ""]
    _plot(summary, out / "success.png")
    write_atomic(out / "results.json", json.dumps(summary, indent=1))
    return write_atomic(out / "report.md", "\n".join(lines))


def _plot(summary: dict, path: Path) -> None:
    tasks = summary["tasks"] + list(summary["groups"]) + ["avg"]
    methods = list(summary["methods"])
    width = 0.8 / max(1, len(methods))
    fig = Figure(figsize=(1.6 + 1.4 * len(tasks), 3.6), dpi=120)
    ax = fig.subplots()
    for i, method in enumerate(methods):
        row = summary["methods"][method]
        cells = [row["tasks"].get(t) for t in summary["tasks"]] + list(row["groups"].values()) + [row["average"]]
        xs = [j + (i - (len(methods) - 1) / 2) * width for j in range(len(tasks))]
        rates = [100 * c["rate"] if c else 0.0 for c in cells]
        errs = [[100 * (c["rate"] - c["ci_low"]) if c else 0 for c in cells], [100 * (c["ci_high"] - c["rate"]) if c else 0 for c in cells]]
        ax.bar(xs, rates, width, yerr=errs, capsize=2, label=method)
    ax.set_xticks(range(len(tasks)), tasks)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, ncol=min(3, len(methods)))
    fig.tight_layout()
    fig.savefig(path)
