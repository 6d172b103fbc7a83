"""The main job: the whole pipeline on one preset, resumable stage by stage, ending with the report.

    python -m recipes.pipeline --preset pipeline_cpu_quick --out runs/main

Stages, in order (each one a recipe of its own; ``<out>`` layout in brackets):

    collect      scripted-expert demonstrations of every task                      [data/]
    stage1       VT-MUSE Stage I (align the visual and tactile ViTs)               [encoder/stage1/]
    stage2       VT-MUSE Stage II (conditional latent), the frozen encoder         [encoder/stage2/]
    bc           per task: act-vision, act-visuotactile, act-vt-muse              [<task>/bc/<variant>/]
    rl           per task: residual PPO over BC act-vt-muse                        [<task>/rl/]
    sb3          per task: SB3 PPO from scratch on the same observation            [<task>/sb3/]
    compare      evaluation of all on the same initial conditions, the report      [report/]

A finished stage leaves ``<out>/stages/<name>.json`` (its duration) and is skipped when the command runs
again; an interrupted stage resumes inside itself where its recipe can (collection, pretraining, BC and
residual PPO and SB3 checkpoint as they go).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import envs
from encoders.presets import load_preset
from recipes import bc, collect, compare, pretrain, rl, sb3_baseline
from vtrl.policies import VARIANTS
from vtrl.training.cli import TorchArgs, parse_args


@dataclass
class Args(TorchArgs):
    """What the main job runs; the stages' own settings live in the presets named here. ``device`` and ``logger``
    go to every training stage and ``device`` to the final evaluations; ``threads`` to pretraining, BC and residual
    PPO (None: one learner thread there) but not SB3 (its preset's)."""

    preset: str = "pipeline_cpu_quick"
    """Pipeline preset (``recipes/configs/<name>.toml``) or path; the flags override it."""
    out: str = "runs/main"
    """The job's run folder."""
    tasks: list[Literal[tuple(envs.TASKS)]] = field(default_factory=lambda: ["LiftBottle"])
    """Tasks, each one end to end."""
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


def main(args: Args) -> Path:
    out = Path(args.out)
    (out / "stages").mkdir(parents=True, exist_ok=True)
    (out / "pipeline.json").write_text(json.dumps(asdict(args), indent=1))
    data, stage1, stage2 = out / "data", out / "encoder" / "stage1", out / "encoder" / "stage2"
    start = time.perf_counter()

    def stage(name: str, run) -> None:
        marker = out / "stages" / f"{name}.json"
        if marker.exists():
            print(f"== {name}: done before, skipped")
            return
        print(f"== {name} ({(time.perf_counter() - start) / 60:.1f} min into the job)", flush=True)
        tic = time.perf_counter()
        run()
        marker.write_text(json.dumps({"seconds": round(time.perf_counter() - tic, 1)}))

    stage("collect", lambda: collect.main(collect.Args(
        tasks=args.tasks, episodes=args.episodes, out=str(data), image_size=args.image_size,
        tactile_shape=args.tactile_shape, bc_per_task=args.bc_per_task, heldout_per_task=args.heldout_per_task)))
    for n, folder, init, steps in ((1, stage1, None, args.stage1_steps), (2, stage2, str(stage1), args.stage2_steps)):
        stage(f"stage{n}", lambda n=n, f=folder, i=init, s=steps: pretrain.main(load_preset(
            pretrain.Args, args.pretrain_preset, preset=args.pretrain_preset, stage=n, data=str(data), out=str(f),
            encoder=i, steps=s, threads=args.threads, device=args.device, logger=args.logger)))
    encoder = str(stage2)
    for task in args.tasks:
        for variant in args.variants:
            stage(f"bc-{task}-{variant}", lambda t=task, v=variant: bc.main(load_preset(
                bc.Args, args.bc_preset, preset=args.bc_preset, variant=v, task=t, data=str(data),
                out=str(out / t / "bc" / v), encoder=encoder if v == "act-vt-muse" else None, steps=args.bc_steps,
                threads=args.threads, device=args.device, logger=args.logger)))
        stage(f"rl-{task}", lambda t=task: rl.main(load_preset(rl.Args, args.rl_preset, base={
            "policy": str(out / t / "bc" / "act-vt-muse"), "task": t, "frames": args.rl_frames,
            "out": str(out / t / "rl"), "preset": args.rl_preset},
            episodes=args.rl_eval_episodes, threads=args.threads, device=args.device, logger=args.logger)))
        stage(f"sb3-{task}", lambda t=task: sb3_baseline.main(load_preset(
            sb3_baseline.Args, sb3_baseline.Args.preset, base={
                "task": t, "encoder": encoder, "frames": args.sb3_frames, "out": str(out / t / "sb3"),
                "image_size": args.image_size, "tactile_shape": args.tactile_shape},
            device=args.device, logger=args.logger)))
    stage("compare", lambda: compare.main(compare.Args(
        root=str(out), tasks=args.tasks, out=str(out / "report"), episodes=args.eval_episodes, videos=args.videos,
        workers=args.eval_workers, device=args.device)))
    report = out / "report" / "report.md"
    print(f"main job finished in {(time.perf_counter() - start) / 60:.1f} min; report: {report}")
    return report


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
