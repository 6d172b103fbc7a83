"""Linear probes: how much of a task's hidden variables a feature carries, by time since first contact.

    rows = ProbeRows.of(replays)                                  # vtrl.data.counterfactual's replays
    record = probe_feature("camera", x, rows, env.unwrapped.hidden_space, test_sequences=[5, 6, 7])
    write_atomic(out / "probes" / "camera.json", json.dumps(record))          # one file per feature
    summary = summarize_probes(load_probes(files))                # computed from those files only
    write_probe_report(summary, out)                              # probes.md, probes.json, probes.png

The protocol, per feature, hidden variable and bin of steps since first contact (``bin_labels``):

* rows: every step of every replay in the bin; a feature row x (D,) per step, its target the replay's value.
* split by action sequence: the replays of ``test_sequences`` are the held-out episodes, so no held-out scene or
  action sequence is seen in training (a replay's siblings differ from it only in the hidden values).
* the probe: closed-form ridge (``ridge_predict``) on standardised features, its alpha chosen from ``ALPHAS`` by
  grouped k-fold cross-validation over the training sequences, then fitted on all training rows of the bin.
  A discrete variable (``spaces.Discrete``) is probed as one-hot targets, the prediction the arg max.
* score per held-out episode: continuous, ``1 - MSE_e / Var(h)``, Var(h) the variance of the hidden value's
  uniform draw (``(high - low)^2 / 12``); discrete, the accuracy of its rows. Their mean over held-out
  episodes is the R^2 against predicting the prior's mean (0: nothing recovered; below 0: worse). Departure
  from the usual R^2 (about the test values' own mean): the known variance makes R^2 a mean over episodes,
  so its bootstrap interval over held-out episodes is ``vtrl.report.interval``'s, and a few held-out
  episodes do not make the denominator noisy.

A bin needs held-out episodes and training rows from >= 2 sequences (for the cross-validation); bins
without them are left out of that feature's file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from matplotlib.figure import Figure

from encoders.atomic import write_atomic
from vtrl.data.counterfactual import BEFORE_CONTACT, Replay
from vtrl.report import CONFIDENCE, RESAMPLES, STAT_SEED, interval, read_record

#: The ridge penalties tried, on standardised features (a penalty alpha shrinks each direction of variance
#: s^2 by s^2 / (s^2 + alpha); rows per bin are 10^2 - 10^4, so 10^-2 is nearly least squares and 10^4 a
#: strong prior towards the training mean).
ALPHAS = (1e-2, 1e-1, 1.0, 10.0, 100.0, 1e3, 1e4)
#: Default bin edges of steps since first contact: before contact, 0-4, 5-9, 10-19, 20 and more.
EDGES = (0, 5, 10, 20)


def bin_labels(edges: tuple[int, ...] = EDGES) -> list[str]:
    """The bins' labels: "before contact", then one per interval [edges[i], edges[i + 1]) and the last open one."""
    if list(edges) != sorted(set(edges)) or not edges or edges[0] != 0:
        raise ValueError(f"bin edges: expected increasing steps since contact starting at 0, found {list(edges)}")
    inner = [f"{a}-{b - 1}" if b - a > 1 else f"{a}" for a, b in zip(edges, edges[1:])]
    return ["before contact", *inner, f"{edges[-1]}+"]


def bin_index(since_contact: torch.Tensor, edges: tuple[int, ...] = EDGES) -> torch.Tensor:
    """(N,) steps since contact (``BEFORE_CONTACT`` before it) -> (N,) index into ``bin_labels(edges)``."""
    return torch.where(since_contact == BEFORE_CONTACT, 0,
                       torch.bucketize(since_contact, torch.tensor(edges), right=True))


# ---------------------------------------------------------------------------------------------- ridge


def _ridge_weights(a: torch.Tensor, y: torch.Tensor, alphas) -> torch.Tensor:
    """Ridge weights (len(alphas), D, C) of standardised features ``a`` (N, D) and centred targets ``y`` (N, C).

    One eigendecomposition of the smaller Gram matrix serves every alpha: with A^T A = V diag(l) V^T,
    w = V diag(1 / (l + alpha)) V^T A^T y; with fewer rows than features, A A^T = U diag(l) U^T and
    w = A^T U diag(1 / (l + alpha)) U^T y, the same map. Exact for any N and D, float64."""
    if len(a) >= a.shape[1]:
        eigenvalues, v = torch.linalg.eigh(a.T @ a)  # (D,), (D, D)
        left, right = v, v.T @ (a.T @ y)  # (D, D), (D, C)
    else:
        eigenvalues, u = torch.linalg.eigh(a @ a.T)  # (N,), (N, N)
        left, right = a.T @ u, u.T @ y  # (D, N), (N, C)
    inverse = torch.stack([1 / (eigenvalues.clamp_min(0) + alpha) for alpha in alphas])  # (K, r)
    return torch.einsum("dr,kr,rc->kdc", left, inverse, right)  # (K, D, C)


def ridge_predict(x: torch.Tensor, y: torch.Tensor, alphas, x_eval: torch.Tensor) -> torch.Tensor:
    """Predictions on ``x_eval`` (M, D) of the ridge maps minimising ``|A w - (y - mean y)|^2 + alpha |w|^2`` on the
    standardised features A of ``x`` (N, D), ``y`` (N, C), for every alpha: (len(alphas), M, C), float64."""
    if x.ndim != 2 or y.ndim != 2 or len(y) != len(x) or x_eval.shape[1:] != x.shape[1:]:
        raise ValueError(f"ridge_predict: expected x (N, D), y (N, C) and x_eval (M, D), found {tuple(x.shape)}, "
                         f"{tuple(y.shape)} and {tuple(x_eval.shape)}")
    mean, std = x.double().mean(0), x.double().std(0, unbiased=False)  # (D,) each
    scale = torch.where(std > 1e-12, std, torch.ones_like(std))  # a feature constant over the rows maps to 0
    a, b = (x.double() - mean) / scale, (x_eval.double() - mean) / scale  # (N, D), (M, D)
    y = y.double()
    return b @ _ridge_weights(a, y - y.mean(0), alphas) + y.mean(0)  # (K, M, C)


# ---------------------------------------------------------------------------------------------- protocol


@dataclass
class ProbeRows:
    """The rows a probe reads: one per step of every replay, in replay order."""

    episode: torch.Tensor
    """(N,) int64: the row's replay (its index in ``episodes``)."""
    sequence: torch.Tensor
    """(N,) int64: its action sequence, the group of the train/test split."""
    since_contact: torch.Tensor
    """(N,) int64: steps since first contact (``BEFORE_CONTACT`` before it)."""
    episodes: list[dict]
    """Per replay: ``episode``, ``sequence``, ``seed``, ``replay``, ``hidden``, ``length`` (steps), ``first_contact``."""

    @classmethod
    def of(cls, replays: list[Replay]) -> ProbeRows:
        """The rows of ``replays`` (their ``steps`` are not read: features come separately, in the same order)."""
        episodes, index = [], []
        for i, r in enumerate(replays):
            contact = np.flatnonzero(r.since_contact == 0)
            episodes.append({"episode": i, "sequence": r.sequence, "seed": r.seed, "replay": r.replay,
                             "hidden": r.hidden, "length": len(r.since_contact),
                             "first_contact": int(contact[0]) if len(contact) else None})
            index.append(torch.stack([torch.full((len(r.since_contact),), v) for v in (i, r.sequence)]
                                     + [torch.as_tensor(r.since_contact)]))  # (3, T + 1)
        episode, sequence, since = torch.cat(index, dim=1).long()  # (N,) each
        return cls(episode, sequence, since, episodes)

    def target(self, name: str) -> torch.Tensor:
        """(N,) float64: the hidden variable ``name`` of each row's replay."""
        values = torch.tensor([e["hidden"][name] for e in self.episodes], dtype=torch.float64)
        return values[self.episode]


def _target_kind(space: spaces.Space) -> tuple[str, float | None]:
    """("continuous", the variance of a uniform draw over the Box) or ("discrete", None)."""
    if isinstance(space, spaces.Box) and space.shape == () and np.isfinite(space.low).all() and np.isfinite(space.high).all():
        return "continuous", float((space.high - space.low) ** 2 / 12)
    if isinstance(space, spaces.Discrete):
        return "discrete", None
    raise ValueError(f"hidden variable space: expected a bounded scalar Box or a Discrete, found {space}")


def _episode_scores(pred: torch.Tensor, y: torch.Tensor, episode: torch.Tensor, kind: str, variance: float | None,
                    space: spaces.Space) -> dict[int, dict]:
    """Per episode: rows, the score (1 - MSE / Var, or accuracy) and the MSE (continuous). ``pred`` (M, C)."""
    out = {}
    for e in episode.unique().tolist():
        sel = episode == e
        if kind == "continuous":
            mse = float((pred[sel, 0] - y[sel]).pow(2).mean())
            out[e] = {"rows": int(sel.sum()), "score": 1 - mse / variance, "mse": mse}
        else:
            guess = pred[sel].argmax(1) + int(space.start)  # (m,) the class with the largest one-hot output
            out[e] = {"rows": int(sel.sum()), "score": float((guess == y[sel].long()).double().mean())}
    return out


def _targets(y: torch.Tensor, kind: str, space: spaces.Space) -> torch.Tensor:
    """(N,) values -> the ridge targets: (N, 1) for a continuous variable, one-hot (N, n) for a discrete one."""
    if kind == "continuous":
        return y[:, None]
    return torch.nn.functional.one_hot(y.long() - int(space.start), int(space.n)).double()


def choose_alpha(x: torch.Tensor, y: torch.Tensor, episode: torch.Tensor, groups: torch.Tensor, kind: str,
                 variance: float | None, space: spaces.Space, alphas=ALPHAS, folds: int = 3) -> float:
    """The alpha of ``alphas`` with the best mean held-out episode score over grouped k-fold cross-validation
    (the sorted ids of ``groups`` (N,) dealt round-robin into ``min(folds, #groups)`` folds); ties go to the larger
    alpha. ``x`` (N, D), ``y`` (N,) the values."""
    ids = groups.unique()
    if len(ids) < 2:
        raise ValueError(f"choosing alpha needs training rows from >= 2 groups, found {ids.tolist()}")
    k = min(folds, len(ids))
    totals = torch.zeros(len(alphas), dtype=torch.float64)
    targets = _targets(y, kind, space)
    for f in range(k):
        held = torch.isin(groups, ids[f::k])  # (N,)
        preds = ridge_predict(x[~held], targets[~held], alphas, x[held])  # (K, M, C)
        for i, pred in enumerate(preds):
            scores = _episode_scores(pred, y[held], episode[held], kind, variance, space)
            totals[i] += sum(s["score"] for s in scores.values()) / len(scores)
    best = max(range(len(alphas)), key=lambda i: (float(totals[i]), alphas[i]))
    return float(alphas[best])


def probe_feature(feature: str, x: torch.Tensor, rows: ProbeRows, hidden_space: spaces.Dict,
                  test_sequences: list[int], edges: tuple[int, ...] = EDGES, alphas=ALPHAS, folds: int = 3) -> dict:
    """The probe record of one feature: per hidden variable and bin, the chosen alpha and every held-out
    episode's score (the module docstring's protocol). ``x`` (N, D), one row per row of ``rows``."""
    if x.ndim != 2 or len(x) != len(rows.episode):
        raise ValueError(f"feature {feature!r}: expected ({len(rows.episode)}, D) rows, one per replay step, found "
                         f"{tuple(x.shape)}")
    labels, bins = bin_labels(edges), bin_index(rows.since_contact, edges)
    test = torch.isin(rows.sequence, torch.tensor(test_sequences, dtype=torch.int64))  # (N,)
    hidden = {}
    for name, space in hidden_space.spaces.items():
        kind, variance = _target_kind(space)
        y, per_bin = rows.target(name), {}
        for b, label in enumerate(labels):
            train, held = (bins == b) & ~test, (bins == b) & test
            if not held.any() or len(rows.sequence[train].unique()) < 2:
                continue
            alpha = choose_alpha(x[train], y[train], rows.episode[train], rows.sequence[train], kind, variance, space,
                                 alphas, folds)
            pred = ridge_predict(x[train], _targets(y[train], kind, space), [alpha], x[held])[0]  # (M, C)
            scores = _episode_scores(pred, y[held], rows.episode[held], kind, variance, space)
            episodes = [{"episode": e, "sequence": rows.episodes[e]["sequence"], "seed": rows.episodes[e]["seed"],
                         "value": rows.episodes[e]["hidden"][name], **s} for e, s in scores.items()]
            per_bin[label] = {"alpha": alpha, "train_rows": int(train.sum()),
                              "train_episodes": len(rows.episode[train].unique()), "episodes": episodes}
        hidden[name] = {"kind": kind, "variance": variance, "bins": per_bin}
    return {"feature": feature, "dim": int(x.shape[1]), "bins": labels, "edges": list(edges), "alphas": list(alphas),
            "folds": folds, "test_sequences": sorted(test_sequences), "hidden": hidden}


# ---------------------------------------------------------------------------------------------- the table


def load_probes(paths: list[str | Path]) -> list[dict]:
    """Probe records (``probe_feature``, with ``task`` and ``settings`` added by the caller) from JSON files."""
    records = []
    for path in paths:
        record = read_record(path, "a probe record", "probe again")
        missing = {"task", "feature", "hidden", "bins", "test_sequences", "settings"} - set(record)
        if missing:
            raise ValueError(f"{path} is not a probe record (missing {sorted(missing)})")
        records.append({**record, "file": str(path)})
    return records


def summarize_probes(records: list[dict]) -> dict:
    """Per task, hidden variable, feature and bin: the mean score over held-out episodes with its bootstrap 95 %
    interval (``vtrl.report.interval``) and the number of episodes. Records of one task must come from the same
    replays and split (their ``settings`` and ``test_sequences``), or they are refused."""
    tasks: dict = {}
    for record in records:
        task = tasks.setdefault(record["task"], {"settings": record["settings"], "bins": record["bins"],
                                                 "test_sequences": record["test_sequences"], "hidden": {}})
        for key in ("settings", "bins", "test_sequences"):
            if task[key] != record[key]:
                raise ValueError(f"{record['file']}: its {key} differ from the other {record['task']} probes' "
                                 f"({record[key]} vs {task[key]}): probe every feature of a task on the same replays")
        for name, probe in record["hidden"].items():
            cells = task["hidden"].setdefault(name, {"kind": probe["kind"], "features": {}})["features"]
            cells[record["feature"]] = {"dim": record["dim"], "file": record["file"], "bins": {
                label: {**interval(torch.tensor([e["score"] for e in b["episodes"]], dtype=torch.float64)),
                        "episodes": len(b["episodes"]), "alpha": b["alpha"]}
                for label, b in probe["bins"].items()}}
    return {"tasks": tasks, "bootstrap": {"resamples": RESAMPLES, "confidence": CONFIDENCE, "seed": STAT_SEED}}


def _cell(c: dict | None) -> str:
    return "–" if c is None else f"{c['rate']:.2f} [{c['ci_low']:.2f}, {c['ci_high']:.2f}]"


def probe_tables(summary: dict, task: str, level: str = "###") -> str:
    """The Markdown tables of ``task``: one per hidden variable, a row per feature, a column per bin."""
    entry = summary["tasks"][task]
    lines = []
    for name, var in entry["hidden"].items():
        metric = "R²" if var["kind"] == "continuous" else "accuracy"
        lines += [f"{level} {task}: {name} ({metric})", "", "| feature (dim) | " + " | ".join(entry["bins"]) + " |",
                  "|---|" + "---|" * len(entry["bins"])]
        for feature, cells in var["features"].items():
            lines.append(f"| {feature} ({cells['dim']}) | "
                         + " | ".join(_cell(cells["bins"].get(b)) for b in entry["bins"]) + " |")
        episodes = {b: c["bins"][b]["episodes"] for c in var["features"].values() for b in entry["bins"] if b in c["bins"]}
        lines += ["", "Held-out episodes per bin: " + ", ".join(f"{b}: {n}" for b, n in episodes.items()) + ".", ""]
    return "\n".join(lines)


def write_probe_report(summary: dict, out: str | Path) -> Path:
    """``probes.md``, ``probes.json`` and ``probes_<task>.png`` in ``out``; returns the Markdown file."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Probes of the hidden variables", "",
             "Closed-form ridge probes (vtrl/probes.py) on counterfactual replays: fixed action sequences replayed "
             "under sampled hidden values, so that only those differ. Fitted on the replays of the training action "
             "sequences, scored on those of the held-out ones, by steps since first contact. R² = 1 − MSE / Var(h) "
             "(Var of the hidden value's uniform draw; 0 = no better than its mean), accuracy for a discrete "
             f"variable; [95 % bootstrap interval over held-out episodes, {RESAMPLES} resamples, seed {STAT_SEED}].", ""]
    for task, entry in summary["tasks"].items():
        lines += [probe_tables(summary, task, level="##"), f"Settings: `{json.dumps(entry['settings'])}`.", "",
                  f"![probe quality against time since contact](probes_{task}.png)", ""]
        _plot(summary, task, out / f"probes_{task}.png")
    write_atomic(out / "probes.json", json.dumps(summary, indent=1))
    return write_atomic(out / "probes.md", "\n".join(lines))


def _plot(summary: dict, task: str, path: Path) -> None:
    entry = summary["tasks"][task]
    bins, variables = entry["bins"], list(entry["hidden"].items())
    fig = Figure(figsize=(1.2 + 3.4 * len(variables), 3.4), dpi=120)
    axes = fig.subplots(1, len(variables), squeeze=False)[0]
    for ax, (name, var) in zip(axes, variables):
        shift = 0.3 / max(1, len(var["features"]))  # features side by side within a bin
        for j, (feature, cells) in enumerate(var["features"].items()):
            xs = [i for i, b in enumerate(bins) if b in cells["bins"]]
            c = [cells["bins"][bins[i]] for i in xs]
            xs = [i + (j - (len(var["features"]) - 1) / 2) * shift for i in xs]
            rates = [x["rate"] for x in c]
            errs = [[x["rate"] - x["ci_low"] for x in c], [x["ci_high"] - x["rate"] for x in c]]
            ax.errorbar(xs, rates, yerr=errs, marker="o", capsize=2, label=feature)
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_xticks(range(len(bins)), bins, fontsize=7)
        ax.set_xlabel("steps since first contact")
        ax.set_ylabel("R²" if var["kind"] == "continuous" else "accuracy")
        ax.set_ylim(max(-1.0, ax.get_ylim()[0]), 1.05)
        ax.set_title(f"{task}: {name}", fontsize=9)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
