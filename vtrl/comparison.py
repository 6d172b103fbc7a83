"""BC-only against RL-tuned: learning curves and plain-language verdicts, computed from per-episode files.

    curve = evaluation_curve("runs/rl")              # from <run>/evals/frames_<n>.json, one point per file
    train = training_curve("runs/rl/episodes.csv")   # success of the training episodes, binned by frames
    plot_curves({"residual PPO (eval)": curve, ...}, "curves.png", levels={"BC only": 0.42})
    verdicts(summary, "act-vt-muse + residual PPO", "act-vt-muse")   # one sentence per task

A verdict calls a difference an improvement (or a loss) only when the paired 95 % interval excludes 0;
otherwise it says the methods are not distinguishable on these initial conditions.
"""

from __future__ import annotations

import csv
from pathlib import Path

import torch
from matplotlib.figure import Figure

from vtrl.report import interval, read_record


def evaluation_curve(run_dir: str | Path) -> list[dict]:
    """Success on the fixed initial conditions against environment frames: one point per evaluation file
    ``<run_dir>/evals/frames_<n>.json`` (``recipes/rl.py``), with its bootstrap interval."""
    files = sorted(Path(run_dir, "evals").glob("frames_*.json"))
    if not files:
        raise FileNotFoundError(f"no evaluation files under {Path(run_dir, 'evals')}: run recipes/rl.py first")
    points = []
    for path in files:
        record = read_record(path, "an evaluation during RL", "compare again (that point of the curve is lost)")
        successes = torch.tensor([float(e["success"]) for e in record["episodes"]])
        points.append({"frames": int(record["frames"]), **interval(successes), "episodes": len(successes),
                       "file": str(path)})
    return sorted(points, key=lambda p: p["frames"])


def training_curve(episodes_csv: str | Path, bin_frames: int) -> list[dict]:
    """Success of the training episodes (exploring, on random initial conditions) in bins of ``bin_frames``
    frames, from a CSV with columns ``frames`` (frames done when the episode was logged) and ``success``."""
    rows = list(csv.DictReader(Path(episodes_csv).open()))
    if not rows:
        return []
    bins: dict[int, list[float]] = {}
    for row in rows:
        end = -(-int(row["frames"]) // bin_frames) * bin_frames  # the bin's right edge
        bins.setdefault(end, []).append(float(row["success"]))
    return [{"frames": end, "rate": sum(v) / len(v), "episodes": len(v)} for end, v in sorted(bins.items())]


def plot_curves(curves: dict[str, list[dict]], path: str | Path, levels: dict[str, float] | None = None,
                title: str = "") -> Path:
    """Success (%) against environment frames, one line per curve (shaded intervals where the points have
    them), and horizontal lines at ``levels`` (e.g. the BC policy's rate)."""
    fig = Figure(figsize=(5.6, 3.6), dpi=120)
    ax = fig.subplots()
    for label, points in curves.items():
        if not points:
            continue
        xs = [p["frames"] for p in points]
        ax.plot(xs, [100 * p["rate"] for p in points], marker="o", ms=3, label=label)
        if "ci_low" in points[0]:
            ax.fill_between(xs, [100 * p["ci_low"] for p in points], [100 * p["ci_high"] for p in points], alpha=0.2)
    for i, (label, rate) in enumerate((levels or {}).items()):
        ax.axhline(100 * rate, ls="--", lw=1, color=f"C{len(curves) + i}", label=label)
    ax.set_xlabel("environment frames")
    ax.set_ylabel("success (%)")
    ax.set_ylim(-2, 102)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def verdicts(summary: dict, method: str, reference: str) -> list[str]:
    """One sentence per task on ``method`` against ``reference``, from ``summary["comparisons"]``
    (``vtrl.report.summarize`` with ``reference``)."""
    comparison = summary["comparisons"].get(f"{method} vs {reference}")
    if comparison is None:
        raise KeyError(f"the summary compares {list(summary['comparisons'])}, not {method} vs {reference}")
    lines = []
    for task, c in comparison.items():
        diff = (f"{100 * c['estimate']:+.0f} points [{100 * c['ci_low']:+.0f}, {100 * c['ci_high']:+.0f}], "
                f"P(improvement) = {c['probability_of_improvement']:.2f}")
        if c["ci_low"] > 0:
            lines.append(f"{task}: {method} beats {reference} ({diff}).")
        elif c["ci_high"] < 0:
            lines.append(f"{task}: {method} is worse than {reference} ({diff}).")
        else:
            lines.append(f"{task}: {method} does not beat {reference} on these initial conditions ({diff}); "
                         "the interval includes no change.")
    return lines


#: A validation curve counts as still falling when its last quarter of steps lowered it by more than this share.
STILL_FALLING = 0.02


def validation_trend(curve_csv: str | Path, tail: float = 0.25) -> dict | None:
    """A training run's validation curve (a CSV logger's ``step,value`` rows, e.g. BC's ``val/l1_loss``): its
    first and last values and its relative fall over the last ``tail`` of the steps; None without such a file
    (another logger, or no held-out split) or with fewer than two points."""
    path = Path(curve_csv)
    if not path.exists():
        return None
    rows = [(int(float(step)), float(value)) for step, value in csv.reader(path.open()) if step]
    if len(rows) < 2:
        return None
    steps = [s for s, _ in rows]
    cut = steps[-1] - tail * (steps[-1] - steps[0])
    before = [v for s, v in rows if s <= cut][-1]  # the value a quarter of the run before its end
    return {"first": rows[0][1], "last": rows[-1][1], "first_step": steps[0], "last_step": steps[-1],
            "tail_fall": (before - rows[-1][1]) / abs(before) if before else 0.0}


def budget_notes(curves: dict[str, Path], episodes: int) -> list[str]:
    """What a run's budget can and cannot show, in sentences: whether each BC policy's validation loss was still
    falling when training stopped (``curves``: method -> its ``val/l1_loss`` CSV), and the smallest success-rate
    difference ``episodes`` initial conditions resolve."""
    half_width = 100 * 1.96 * (0.25 / episodes) ** 0.5  # a 50 % rate's binomial 95 % interval, half its width
    lines = [f"- With {episodes} initial conditions a success rate near 50 % is known to about ±{half_width:.0f} "
             f"points: smaller differences between methods cannot be told apart here."]
    for method, path in curves.items():
        trend = validation_trend(path)
        if trend is None:
            lines.append(f"- {method}: no validation curve of two or more points at {path} (another logger, no "
                         f"held-out split, or too few steps).")
            continue
        state = (f"still falling, by more than {100 * STILL_FALLING:.0f} %: the policy is not trained to the end of "
                 f"what this data gives" if trend["tail_fall"] > STILL_FALLING else
                 f"levelling off, at most {100 * STILL_FALLING:.0f} %")
        lines.append(f"- {method}: held-out L1 {trend['first']:.3f} at step {trend['first_step']} -> {trend['last']:.3f} "
                     f"at step {trend['last_step']}, {100 * trend['tail_fall']:.1f} % lower over the last quarter "
                     f"of training ({state}).")
    return lines
