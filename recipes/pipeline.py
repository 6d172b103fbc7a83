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

import argparse
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import envs
from recipes import bc, collect, compare, pretrain, rl, sb3_baseline
from encoders.presets import load_preset
from vtrl.run_info import RunInfo


@dataclass
class PipelineConfig:
    """What the main job runs; the stages' own settings live in the presets named here."""

    tasks: list[str] = field(default_factory=lambda: ["LiftBottle"])
    episodes: int = 60
    """Demonstrations per task: the BC split (``bc_per_task``) plus the held-out split (10)."""
    bc_per_task: int = 50
    heldout_per_task: int = 10
    pretrain_preset: str = "pretrain_cpu_quick"
    stage1_steps: int | None = None
    """Optimiser steps of Stage I (None: the pretraining preset's); likewise ``stage2_steps``, ``bc_steps``."""
    stage2_steps: int | None = None
    bc_preset: str = "bc_cpu_quick"
    bc_steps: int | None = None
    variants: list[str] = field(default_factory=lambda: ["act-vision", "act-visuotactile", "act-vt-muse"])
    rl_preset: str = "rl_cpu_quick"
    rl_frames: int = 20480
    rl_eval_episodes: int | None = None
    """Episodes of each evaluation during residual PPO (None: the RL preset's)."""
    sb3_frames: int = 20480
    eval_episodes: int = 100
    eval_workers: int = 2
    """Processes of the final evaluations (1: in the pipeline's process)."""
    videos: int = 2
    threads: int = 2
    """torch threads of the single-process learners (pretraining, BC); residual PPO's learner uses 1."""


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="pipeline_cpu_quick")
    parser.add_argument("--out", default="runs/main")
    parser.add_argument("--tasks", nargs="+", default=None, choices=list(envs.TASKS), help="default: the preset's")
    args = parser.parse_args(argv)
    cfg = load_preset(PipelineConfig, args.preset, tasks=args.tasks)
    out = Path(args.out)
    (out / "stages").mkdir(parents=True, exist_ok=True)
    (out / "pipeline.json").write_text(json.dumps({"preset": args.preset, **asdict(cfg)}, indent=1))
    data, stage1, stage2 = out / "data", out / "encoder" / "stage1", out / "encoder" / "stage2"
    threads = ["--threads", str(cfg.threads)]

    def steps(n: int | None) -> list[str]:
        return [] if n is None else ["--steps", str(n)]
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

    stage("collect", lambda: collect.main(["--tasks", *cfg.tasks, "--episodes", str(cfg.episodes), "--out", str(data),
                                           "--bc-per-task", str(cfg.bc_per_task), "--heldout-per-task",
                                           str(cfg.heldout_per_task)]))
    stage("stage1", lambda: pretrain.main(["--stage", "1", "--data", str(data), "--out", str(stage1), "--preset",
                                           cfg.pretrain_preset, *steps(cfg.stage1_steps), *threads]))
    stage("stage2", lambda: pretrain.main(["--stage", "2", "--data", str(data), "--out", str(stage2), "--init",
                                           str(stage1), "--preset", cfg.pretrain_preset,
                                           *steps(cfg.stage2_steps), *threads]))
    encoder = str(stage2)
    for task in cfg.tasks:
        for variant in cfg.variants:
            extra = ["--encoder", encoder] if variant == "act-vt-muse" else []
            stage(f"bc-{task}-{variant}", lambda t=task, v=variant, e=extra: bc.main(
                ["--policy", v, "--task", t, "--data", str(data), "--out", str(out / t / "bc" / v), "--preset",
                 cfg.bc_preset, *steps(cfg.bc_steps), *e, *threads]))
        stage(f"rl-{task}", lambda t=task: rl.main(load_preset(rl.Args, cfg.rl_preset, base={
            "policy": str(out / t / "bc" / "act-vt-muse"), "task": t, "frames": cfg.rl_frames,
            "out": str(out / t / "rl"), "preset": cfg.rl_preset}, episodes=cfg.rl_eval_episodes)))
        stage(f"sb3-{task}", lambda t=task: _sb3(t, encoder, out, cfg))
    stage("compare", lambda: compare.main(["--root", str(out), "--tasks", *cfg.tasks, "--episodes",
                                           str(cfg.eval_episodes), "--videos", str(cfg.videos),
                                           "--workers", str(cfg.eval_workers),
                                           "--out", str(out / "report")]))
    report = out / "report" / "report.md"
    print(f"main job finished in {(time.perf_counter() - start) / 60:.1f} min; report: {report}")
    return report


def _sb3(task: str, encoder: str, out: Path, cfg: PipelineConfig) -> None:
    env = RunInfo.read(out / task / "bc" / "act-vt-muse").env
    sb3_baseline.main(load_preset(sb3_baseline.Args, sb3_baseline.Args.preset, base={
        "task": task, "encoder": encoder, "frames": cfg.sb3_frames, "out": str(out / task / "sb3"),
        "image_size": env["image_size"], "tactile_shape": env["tactile_shape"]}))


if __name__ == "__main__":
    main()
