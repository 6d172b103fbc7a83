"""Compare BC-only against RL-tuned success per task, with baselines, and write the report.

    python -m recipes.compare --root runs/main --tasks LiftBottle --episodes 50 --out runs/main/report

Reads the run folders the main job writes (``recipes/pipeline.py``), per task; each is evaluated through
the policy it holds (``encoders.find_checkpoint``):

    <root>/<task>/bc/<variant>/     act-vision, act-visuotactile, act-vt-muse (BC only; checkpoint/)
    <root>/<task>/rl/               residual PPO over act-vt-muse (policy/, evals/, episodes.csv)
    <root>/<task>/sb3/              SB3 PPO from scratch on the same observation (policy/, episodes.csv)
    <root>/<task>/bc/act-vt-muse-<ablation>/   act-vt-muse on an ablated encoder (``--ablations``: the paper's
                                               Tables 3-5, named as in ``recipes.pretrain.study_ablation``)
    <root>/<task>/probe/            the probes of the hidden variables (recipes/probe.py; probes/<feature>.json)

Every method is evaluated on the same ``--episodes`` fixed initial conditions (one result file per method
and task under ``<out>/results/``, reused when present); the table, the paired comparisons against BC-only
act-vt-muse, the verdicts and the learning curves are all computed from those files and from the RL run's
own per-episode evaluation files; each task's probe tables from its probe files. Writes ``report.md``, ``results.json``, ``success.png``,
``curves_<task>.png`` and rollout videos of BC-only and RL-tuned act-vt-muse under ``<out>/videos/``.
Each of the ``--workers`` evaluation processes runs torch on ``--threads`` threads and the policies on
``--device``. It writes result files and a report, not metrics, so it takes no ``--logger``.
``--n-action-steps`` and ``--temporal-ensembling`` choose how the ACT policies (BC, and the RL-tuned policy's
base) execute their action chunks, without retraining (``recipes/evaluate.py``); SB3's policy has no chunks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from encoders import find_checkpoint
from encoders.atomic import write_atomic
from recipes.pretrain import study_ablation
from vtrl.comparison import budget_notes, evaluation_curve, plot_curves, training_curve, verdicts
from vtrl.evaluation import POLICY_KINDS, evaluate, initial_conditions, write_result
from vtrl.policies import Execution
from vtrl.probes import load_probes, probe_tables, summarize_probes
from vtrl.report import load_results, read_record, summarize, write_report
from vtrl.run_info import RunInfo
from vtrl.run_lock import locks_out
from vtrl.training.cli import EvaluationArgs, parse_args, torch_device

OURS, TUNED, SB3 = "act-vt-muse (BC)", "act-vt-muse + residual PPO", "SB3 PPO from scratch"
#: method -> its run folder under <root>/<task>/
METHODS = {
    "act-vision (BC)": "bc/act-vision",
    "act-visuotactile (BC)": "bc/act-visuotactile",
    OURS: "bc/act-vt-muse",
    TUNED: "rl",
    SB3: "sb3",
}


@dataclass
class Args(EvaluationArgs):
    """Which runs to compare, on how many initial conditions."""

    root: str
    """The main job's run folder (recipes/pipeline.py)."""
    tasks: list[str]
    """Tasks to compare on (registered names, ``envs.TASKS``)."""
    out: str
    """Report folder."""
    videos: int = 2
    """Rollout videos per task of BC-only and RL-tuned ours."""
    ablations: list[str] = field(default_factory=list)
    """Encoder ablations to compare (``recipes.pipeline``'s ``encoder_ablations``), each act-vt-muse BC on its encoder."""


def methods(ablations: list[str]) -> dict[str, tuple[str, str]]:
    """Method label -> (its run folder under ``<root>/<task>/``, the stem of its result file), for the fixed methods
    and then the ablations, labelled as in the paper (``act-vt-muse w/o Tac (BC)``)."""
    table = {method: (rel, {TUNED: "act-vt-muse-tuned", SB3: "SB3"}.get(method, Path(rel).name))
             for method, rel in METHODS.items()}
    for name in ablations:
        label = study_ablation(name)[2]
        table[f"act-vt-muse {label} (BC)"] = (f"bc/act-vt-muse-{name}", f"act-vt-muse-{name}")
    return table


@locks_out
def main(args: Args) -> Path:
    device = torch_device(args)  # --device cuda without a GPU: refused here, before any evaluation
    root, out = Path(args.root), Path(args.out)

    # ---------------------------------------------------------------- evaluate every method on the same seeds
    files, labels = [], {}
    table = methods(args.ablations)
    for task in args.tasks:
        for method, (rel, stem) in table.items():
            try:
                folder = find_checkpoint(root / task / rel, POLICY_KINDS)
            except FileNotFoundError:
                print(f"{task}: no {method} policy in {root / task / rel}; left out")
                continue
            path = out / "results" / task / f"{stem}.json"
            execution = args.execution() if method != SB3 else None  # SB3's policy has no action chunks
            if not _is_current(path, args.episodes, execution):
                videos = args.videos if method in (OURS, TUNED) else 0
                result = evaluate(folder, task, args.episodes, args.workers, videos, out / "videos" / path.stem,
                                  threads=args.threads, device=str(device), amp=args.amp, tf32=args.tf32,
                                  execution=execution)
                write_result(result, path)
            files.append(path)
            labels[str(path)] = method
    results = load_results(files)

    # ---------------------------------------------------------------- table, paired comparisons, verdicts
    summary = summarize(results, lambda r: labels[r["file"]], reference=OURS)
    lines = ["## Verdicts", ""]
    for method in (TUNED, SB3, "act-vision (BC)", "act-visuotactile (BC)", *list(table)[len(METHODS):]):
        if f"{method} vs {OURS}" in summary["comparisons"]:
            lines += [f"- {line}" for line in verdicts(summary, method, OURS)]

    # ---------------------------------------------------------------- probes of the hidden variables
    probed = [t for t in args.tasks if list((root / t / "probe" / "probes").glob("*.json"))]
    lines += ["", "## Probes of the hidden variables", ""] if probed else []
    for task in probed:
        files = sorted((root / task / "probe" / "probes").glob("*.json"))
        lines += [probe_tables(summarize_probes(load_probes(files)), task),
                  f"Ridge probes of {task}'s hidden variables on held-out counterfactual replays, by steps since first "
                  f"contact (R² = 1 − MSE / Var of the hidden value's draw; [95 % bootstrap interval]); plot and "
                  f"settings: `{root / task / 'probe' / 'probes.md'}`.", ""]

    # ---------------------------------------------------------------- what this budget can show
    bc_curves = {f"{task}, {method}": path for task in args.tasks for method, (rel, _) in table.items()
                 if rel.startswith("bc/") for path in sorted((root / task / rel / "logs").glob("*/scalars/val/l1_loss.csv"))}
    lines += ["", "## What this budget can show", "", *budget_notes(bc_curves, args.episodes)]

    # ---------------------------------------------------------------- learning curves
    curves = {}
    for task in args.tasks:
        rl, sb3 = root / task / "rl", root / task / "sb3"
        if not (rl / "evals").exists():
            continue
        run = RunInfo.read(rl)  # stage "rl": its settings are recipes/rl.py's Args
        bin_frames = run.settings["frames_per_batch"] * 2
        curves[task] = {
            f"{TUNED}, evaluation": evaluation_curve(rl),
            f"{TUNED}, training episodes": training_curve(rl / "episodes.csv", bin_frames),
        }
        if (sb3 / "episodes.csv").exists():
            curves[task][f"{SB3}, training episodes"] = training_curve(sb3 / "episodes.csv", bin_frames)
        levels = {f"{m}, final evaluation": summary["methods"][m]["tasks"][task]["rate"]
                  for m in (OURS, "act-vision (BC)") if task in summary["methods"].get(m, {}).get("tasks", {})}
        plot_curves(curves[task], out / f"curves_{task}.png", levels, title=task)
        first = curves[task][f"{TUNED}, evaluation"][0]
        lines += ["", f"### {task}: learning curve", "",
                  f"Residual PPO ran {run.settings['total_frames']} frames "
                  f"({run.settings['num_envs'] * run.settings['num_collectors']} envs). Its evaluation at "
                  f"{first['frames']} frames (the residual is zero there, so this is the BC policy) succeeded in "
                  f"{100 * first['rate']:.0f} % of {first['episodes']} episodes.", "",
                  f"![learning curves](curves_{task}.png)"]
    write_atomic(out / "curves.json", json.dumps(curves, indent=1))
    videos = sorted((out / "videos").glob("*/*.mp4"))
    if videos:
        lines += ["", "Rollout videos (camera image beside both tactile images): "
                  + ", ".join(f"[{v.parent.name}/{v.name}](videos/{v.parent.name}/{v.name})" for v in videos)]

    # ---------------------------------------------------------------- the report
    notes = "\n".join(lines + ["", f"Initial conditions: reset seeds {initial_conditions(args.episodes)[0]} to "
                               f"{initial_conditions(args.episodes)[-1]}, the same for every method. Result files: "
                               "`results/<task>/*.json`."]
                      + ([f"Action chunks executed with {args.execution().overrides()} instead of each "
                          "checkpoint's setting (SB3 has no chunks)."] if args.execution() else []))
    path = write_report(summary, out, title="BC-only against RL-tuned, with baselines: success rate (%)", notes=notes)
    print(f"report: {path}")
    return path


def _is_current(path: Path, episodes: int, execution: Execution | None) -> bool:
    """A result file already evaluated on exactly these initial conditions and with this execution, in the current
    format (a resumed comparison)."""
    if not path.exists():
        return False
    record = read_record(path, "an evaluation result", "compare again")
    override = execution.overrides() if execution else None
    return ("execution_override" in record and record["execution_override"] == override
            and record.get("seeds") == initial_conditions(episodes))


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
