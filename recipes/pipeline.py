"""The main job: the whole pipeline on one preset, resumable stage by stage, ending with the report.

    python -m recipes.pipeline --preset pipeline_cpu_quick --out runs/main

Stages, in order (each one a recipe of its own; ``<out>`` layout in brackets):

    collect      scripted-expert demonstrations of every task                      [data/]
    stage1       VT-MUSE Stage I (align the visual and tactile ViTs)               [encoder/stage1/]
    stage2       VT-MUSE Stage II (conditional latent), the frozen encoder         [encoder/stage2/]
    ablations    the paper's encoder ablations asked for (``encoder_ablations``)   [encoder/<ablation>/stage*/]
    bc           per task: act-vision, act-visuotactile, act-vt-muse              [<task>/bc/<variant>/]
                 and act-vt-muse on each ablated encoder                           [<task>/bc/act-vt-muse-<ablation>/]
    probe        per task: ridge probes of the hidden variables in the features    [<task>/probe/]
    rl           per task: residual PPO over BC act-vt-muse                        [<task>/rl/]
    sb3          per task: SB3 PPO from scratch on the same observation            [<task>/sb3/]
    compare      evaluation of all on the same initial conditions, the report      [report/]
                 (with each task's probe tables)

A finished stage leaves ``<out>/stages/<name>.json`` (its duration and the settings it ran with: its
recipe's ``Args``) and is skipped when the command runs again; an interrupted stage resumes inside itself
where its recipe can (collection, pretraining, BC and residual PPO and SB3 checkpoint as they go). A rerun
whose preset or flags give a finished stage other settings is refused before anything runs or is written,
naming the stage and the fields: a stage rerun silently would leave the later stages (trained on its old
output) and the report mismatched, and a skipped one would leave ``pipeline.json`` describing budgets that
never ran. How a stage runs (``RUNTIME_FIELDS``: threads, device, amp, tf32, compile, logger, workers) may change
between runs.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

import envs
from encoders.atomic import write_atomic
from encoders.checkpoint import check_same_config
from encoders.presets import load_preset
from recipes import bc, collect, compare, pretrain, probe, rl, sb3_baseline
from vtrl.policies import VARIANTS
from vtrl.run_lock import locks_out
from vtrl.training.cli import TorchArgs, parse_args

#: Stage settings that change how a stage runs, not what it computes: a rerun may change them.
RUNTIME_FIELDS = ("threads", "device", "amp", "tf32", "compile", "logger", "workers")


@dataclass
class Args(TorchArgs):
    """What the main job runs; the stages' own settings live in the presets named here. ``device``, ``amp`` and
    ``tf32`` go to every stage that runs torch, ``compile`` and ``logger`` to every training stage, ``threads`` to
    pretraining, BC, the probes and residual PPO (None: one learner thread there) but not SB3 (its preset's)."""

    preset: str = "pipeline_cpu_quick"
    """Pipeline preset (``recipes/configs/<name>.toml``) or path; the flags override it."""
    out: str = "runs/main"
    """The job's run folder."""
    seed: int = 0
    """Seed of every training stage (pretraining, BC, residual PPO and SB3: initial weights, samplers, action
    sampling). The demonstrations, the probes' sequences and the final evaluation's initial conditions do not
    depend on it, so that runs of different seeds learn from the same data and are compared on the same
    conditions, episode by episode."""
    tasks: list[str] = field(default_factory=lambda: ["LiftBottle"])
    """Tasks whose demonstrations are collected and pretrain the encoder (multi-task, as the paper): the built-ins
    or any registered with an expert (``envs.register_task``)."""
    policy_tasks: list[str] | None = None
    """The tasks of ``tasks`` that are cloned, probed, refined, evaluated and reported (None: all of them). The
    paper pretrains one encoder on every task; a study on 2 cores affords its policies on a few."""
    episodes: int = 60
    """Demonstrations per task: the BC split (``bc_per_task``) plus the held-out split and the rest for pretraining."""
    bc_per_task: int = 50
    """Size of the behaviour-cloning split per task."""
    heldout_per_task: int = 10
    """Size of the held-out split per task."""
    image_size: int = 64
    """Side of the camera image, in every stage."""
    tactile_shape: tuple[int, int] = envs.EnvConfig.tactile_shape
    """(rows, cols) of the tactile images, in every stage (the suite's default)."""
    pretrain_preset: str = "pretrain_cpu_quick"
    """Preset of both pretraining stages."""
    stage1_steps: int | None = None
    """Optimiser steps of Stage I (None: the pretraining preset's)."""
    stage2_steps: int | None = None
    """Optimiser steps of Stage II (None: the pretraining preset's)."""
    bc_preset: str = "bc_cpu_quick"
    """Preset of behaviour cloning."""
    bc_steps: int | None = None
    """Optimiser steps of each BC variant (None: the BC preset's)."""
    variants: list[Literal[VARIANTS]] = field(default_factory=lambda: list(VARIANTS))
    """ACT variants cloned per task."""
    encoder_ablations: list[str] = field(default_factory=list)
    """The paper's encoder ablations (its Tables 3-5), each pretrained like the encoder (the same data, presets and
    budgets, changing only what it ablates) and cloned per task as act-vt-muse into ``<task>/bc/act-vt-muse-<name>``:
    names of ``recipes.pretrain.ABLATION_LABELS`` (no-temporal-contrast, no-visual-reconstruction,
    no-depth-prediction, stage1-only) or ``window-<L>``. Those that change only Stage II start from the encoder's
    Stage I."""
    probe_episodes: int = 8
    """Action sequences per task the probes replay (``recipes/probe.py``'s ``episodes``)."""
    probe_replays: int = 6
    """Hidden-value draws each probe sequence is replayed under."""
    probe_heldout: int = 3
    """Probe sequences held out (the probes are scored on their replays)."""
    rl_preset: str = "rl_cpu_quick"
    """Preset of residual PPO."""
    rl_frames: int = 20480
    """Environment steps of residual PPO per task."""
    rl_eval_episodes: int | None = None
    """Episodes of each evaluation during residual PPO (None: the RL preset's)."""
    sb3_frames: int = 20480
    """Environment steps of SB3 PPO per task."""
    eval_episodes: int = 100
    """Initial conditions of the final evaluations per task."""
    eval_workers: int = 2
    """Processes of the final evaluations (1: in the pipeline's process)."""
    videos: int = 2
    """Rollout videos per task of BC-only and RL-tuned act-vt-muse."""


def plan(args: Args) -> list[tuple[str, Callable[[Any], Any], Any]]:
    """The job's stages in order: (name, the recipe's ``main``, its ``Args``)."""
    out = Path(args.out)
    data, stage1 = out / "data", out / "encoder" / "stage1"
    device = {"device": args.device, "amp": args.amp, "tf32": args.tf32}  # every stage that runs torch
    trains = {**device, "compile": args.compile, "logger": args.logger}  # every training stage
    stages = [("collect", collect.main, collect.Args(
        tasks=args.tasks, episodes=args.episodes, out=str(data), image_size=args.image_size,
        tactile_shape=args.tactile_shape, bc_per_task=args.bc_per_task, heldout_per_task=args.heldout_per_task))]

    def pretraining(name: str, n: int, folder: Path, init: Path | None, ablation: str = "none",
                    window_length: int | None = None) -> None:
        stages.append((name, pretrain.main, load_preset(
            pretrain.Args, args.pretrain_preset, preset=args.pretrain_preset, stage=n, data=str(data), out=str(folder),
            encoder=None if init is None else str(init), steps=args.stage1_steps if n == 1 else args.stage2_steps,
            ablation=ablation, window_length=window_length, seed=args.seed, threads=args.threads, **trains)))

    pretraining("stage1", 1, stage1, None)
    pretraining("stage2", 2, out / "encoder" / "stage2", stage1)
    encoders = {"act-vt-muse": out / "encoder" / "stage2"}  # BC folder name -> the encoder it clones with
    for name in args.encoder_ablations:
        ablation, window_length, _ = pretrain.study_ablation(name)
        first = stage1
        if ablation in pretrain.STAGE1_ABLATIONS or window_length is not None:
            first = out / "encoder" / name / "stage1"  # "Stage I only" deploys the encoder's Stage I, not trained again
            pretraining(f"stage1-{name}", 1, first, stage1 if ablation == "stage1-only" else None, ablation, window_length)
        encoders[f"act-vt-muse-{name}"] = first
        if ablation != "stage1-only":  # "Stage I only" deploys its Stage I
            encoders[f"act-vt-muse-{name}"] = out / "encoder" / name / "stage2"
            pretraining(f"stage2-{name}", 2, encoders[f"act-vt-muse-{name}"], first, ablation, window_length)
    for task in _policy_tasks(args):
        clones = [(v, v, encoders["act-vt-muse"] if v == "act-vt-muse" else None) for v in args.variants]
        clones += [("act-vt-muse", folder, encoder) for folder, encoder in encoders.items() if folder != "act-vt-muse"]
        for variant, folder, encoder in clones:
            stages.append((f"bc-{task}-{folder}", bc.main, load_preset(
                bc.Args, args.bc_preset, preset=args.bc_preset, variant=variant, task=task, data=str(data),
                out=str(out / task / "bc" / folder), encoder=None if encoder is None else str(encoder),
                steps=args.bc_steps, seed=args.seed, threads=args.threads, **trains)))
        stages.append((f"probe-{task}", probe.main, probe.Args(
            task=task, out=str(out / task / "probe"), encoder=str(encoders["act-vt-muse"]), episodes=args.probe_episodes,
            ablation_encoders={name: str(encoders[f"act-vt-muse-{name}"]) for name in args.encoder_ablations},
            policy=str(out / task / "bc" / "act-visuotactile") if "act-visuotactile" in args.variants else None,
            replays=args.probe_replays, heldout=args.probe_heldout, image_size=args.image_size,
            tactile_shape=args.tactile_shape, threads=args.threads, **device)))
        stages.append((f"rl-{task}", rl.main, load_preset(rl.Args, args.rl_preset, base={
            "policy": str(out / task / "bc" / "act-vt-muse"), "task": task, "frames": args.rl_frames,
            "out": str(out / task / "rl"), "preset": args.rl_preset},
            episodes=args.rl_eval_episodes, seed=args.seed, threads=args.threads, **trains)))
        stages.append((f"sb3-{task}", sb3_baseline.main, load_preset(sb3_baseline.Args, sb3_baseline.Args.preset, base={
            "task": task, "encoder": str(encoders["act-vt-muse"]), "frames": args.sb3_frames, "out": str(out / task / "sb3"),
            "image_size": args.image_size, "tactile_shape": args.tactile_shape}, seed=args.seed, **trains)))
    stages.append(("compare", compare.main, compare.Args(
        root=str(out), tasks=_policy_tasks(args), out=str(out / "report"), episodes=args.eval_episodes, videos=args.videos,
        workers=args.eval_workers, ablations=args.encoder_ablations, **device)))
    return stages


def _policy_tasks(args: Args) -> list[str]:
    """``policy_tasks`` checked against ``tasks`` (None: ``tasks``)."""
    if args.policy_tasks is None:
        return list(args.tasks)
    unknown = [t for t in args.policy_tasks if t not in args.tasks]
    if unknown or not args.policy_tasks:
        raise SystemExit(f"policy_tasks: expected a non-empty subset of tasks {args.tasks}, found {args.policy_tasks}"
                         f" ({unknown or 'empty'}): a policy needs its task's demonstrations; add the task to tasks, "
                         f"or leave policy_tasks out to run policies on every task")
    return list(args.policy_tasks)


@locks_out
def main(args: Args) -> Path:
    out = Path(args.out)
    stages = plan(args)

    # Every finished stage must have run with the settings it gets now: checked before anything is written.
    done = set()
    for name, _, stage_args in stages:
        if (out / "stages" / f"{name}.json").exists():
            _check_marker(out / "stages" / f"{name}.json", name, stage_args)
            done.add(name)
    write_atomic(out / "pipeline.json", json.dumps(asdict(args), indent=1))
    start = time.perf_counter()
    for name, run, stage_args in stages:
        if name in done:
            print(f"== {name}: done before, skipped")
            continue
        print(f"== {name} ({(time.perf_counter() - start) / 60:.1f} min into the job)", flush=True)
        tic = time.perf_counter()
        run(stage_args)
        write_atomic(out / "stages" / f"{name}.json", json.dumps(
            {"seconds": round(time.perf_counter() - tic, 1), "args": _settings(stage_args)}, indent=1))
    report = out / "report" / "report.md"
    print(f"main job finished in {(time.perf_counter() - start) / 60:.1f} min; report: {report}")
    return report


def _settings(stage_args) -> dict:
    """A stage's ``Args`` in JSON form, less ``RUNTIME_FIELDS``."""
    return {k: v for k, v in json.loads(json.dumps(asdict(stage_args))).items() if k not in RUNTIME_FIELDS}


def _check_marker(marker: Path, name: str, stage_args) -> None:
    """Raise unless the finished stage's marker records the settings ``stage_args`` holds now."""
    try:
        recorded = json.loads(marker.read_text())["args"]
    except (ValueError, KeyError, TypeError):
        raise SystemExit(f"{marker} does not record the settings stage {name} ran with (corrupted, or written by an "
                         f"earlier vtrl): delete it and that stage's folder to run the stage again, or pass a fresh "
                         f"--out") from None
    check_same_config(_settings(stage_args), recorded, f"stage {name} of {marker.parent.parent} ran with other "
                      f"settings than this command gives it (found: what it ran with)", "Rerun with the preset and "
                      f"flags it ran with (pipeline.json holds them), or pass a fresh --out; to redo only that stage "
                      f"and the later ones, delete their markers in {marker.parent} and their folders")


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
