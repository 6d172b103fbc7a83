"""Environment steps/s of the residual PPO loop against Stable-Baselines3 PPO, side by side in one run.

    python benchmarks/rl.py [--frames 4096] [--repeats 2] [--num-envs 8] [--task LiftBottle] [--profile]

Both learn on the same task, observation and number of envs (``--num-envs`` in all), through the same env stack
(``make_rl_env``: the VT-MUSE transform of the CPU quick encoder on the batched side), for the same number of
frames, collection and updates together, with one learner thread each:

* SB3 PPO (``recipes/sb3_baseline.py``: SB3's ``PPO`` on ``TorchRLVecEnv``), no base policy, its envs in one
  ``ParallelEnv`` and the encoder in the learner (the only layout SB3's ``VecEnv`` interface allows);
* residual PPO (``recipes/rl.py``: TorchRL ``Collector``, ``GAE``, ``ClipPPOLoss``), which also runs the frozen
  ACT base policy in the env (``BaseActionTransform``, one chunk per 20 steps), in three layouts:
  - "direct": the same layout as SB3, one ``Collector`` over a ``ParallelEnv`` of all the envs;
  - "process": TorchRL's multi-process collectors, 2 processes of ``num_envs / 2`` envs each, every process
    stepping its envs in turn (a ``SerialEnv``) and running the encoder and base policy batched over them
    (the ``rl_cpu_quick`` preset's layout);
  - "process, 2 x 1": 2 processes of one env each, the layout the preset had before (the encoder at batch 1).

All use 1024-frame rollouts, minibatches of 256 and 4 epochs. The encoder and ACT are the CPU quick presets'
architectures with random weights (their cost does not depend on the weights); evaluations are off. Runs
alternate and each learner's best run counts. ``--profile`` prints the direct layout's top functions (cProfile,
cumulative time; it sees the learner process, where that layout runs the encoder and base policy). Prints
Markdown.
"""

from __future__ import annotations

import cProfile
import pstats
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import vtrl  # noqa: F401  (first: ``envs`` sets MUJOCO_GL before torchrl imports mujoco)
import torch

import envs
from recipes import rl, sb3_baseline
from encoders import Stage2Model, VTMuseConfig, load_preset, save_model
from vtrl.bc import save_training_state
from vtrl.policies import ACTConfig, ACTPolicy
from vtrl.run_info import RunInfo
from vtrl.training.cli import parse_args

#: The env sizes of the CPU quick encoder preset (the observation both learners see).
_QUICK = load_preset(VTMuseConfig, "encoder_cpu_quick")
ENV = {"image_size": _QUICK.image_size, "tactile_shape": list(_QUICK.tactile_size)}

def checkpoints(root: Path, task: str) -> tuple[str, str]:
    """A random-weight quick-preset encoder and act-vt-muse BC checkpoint (with its run.json)."""
    cfg = load_preset(VTMuseConfig, "encoder_cpu_quick")
    torch.manual_seed(0)
    encoder = save_model(root / "encoder", Stage2Model(cfg), cfg, 2, tasks=list(envs.TASKS))
    act = load_preset(ACTConfig, "act_cpu_quick", variant="act-vt-muse")
    stats = {k: {"mean": torch.zeros(shape[0]), "std": torch.ones(shape[0])} for k, shape in act.normalized_keys.items()}
    stats["action"]["std"] = 0.3 * torch.ones(act.action_dim)
    policy = ACTPolicy(act, stats).eval()
    run = RunInfo(stage="bc", seed=0, settings={}, task=task, variant="act-vt-muse", encoder=str(encoder), env=ENV)
    bc = save_training_state(root / "bc", policy, policy.make_optimizer(), run, {"step": 0})
    return str(encoder), str(bc)


def residual_ppo(bc: str, out: Path, frames: int, profile: cProfile.Profile | None = None, **layout) -> float:
    args = load_preset(rl.Args, "rl_cpu_quick", base={"policy": bc, "out": str(out), "frames": frames},
                       eval_at_start=False, eval_every=0, **layout)
    tic = time.perf_counter()  # from the recipe's start: its setup (loading the base and encoder) counts too
    if profile:
        profile.enable()
    rl.main(args)
    if profile:
        profile.disable()
    return frames / (time.perf_counter() - tic)


def sb3_ppo(task: str, encoder: str, out: Path, frames: int, num_envs: int) -> float:
    tic = time.perf_counter()
    sb3_baseline.main(load_preset(sb3_baseline.Args, "sb3_cpu_quick", base={
        "task": task, "encoder": encoder, "out": str(out), "frames": frames, **ENV}, num_envs=num_envs))
    return frames / (time.perf_counter() - tic)


@dataclass
class Args:
    """What to train on, for how long, with how many envs."""

    task: Literal[tuple(envs.TASKS)] = "LiftBottle"
    """The task measured."""
    frames: int = 4096
    """Frames of each training run."""
    repeats: int = 2
    """Runs of each learner; the best counts."""
    num_envs: int = 8
    """Envs in all, for every learner (even: the process layout splits them over 2 collectors)."""
    profile: bool = False
    """Print the direct layout's top functions (cProfile) after the table."""


def main(args: Args):
    if args.num_envs < 2 or args.num_envs % 2:
        raise ValueError(f"--num-envs: expected an even count >= 2 (2 collectors share them), found {args.num_envs}")
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp(prefix="vtrl-bench-rl-"))
    E = args.num_envs
    layouts = {  # label -> the residual PPO run's collection settings
        f"one `Collector` over a `ParallelEnv` of {E}, encoder in the learner":
            {"backend": "direct", "num_collectors": 1, "num_envs": E},
        f"2 process collectors of {E // 2} envs (`SerialEnv`), encoder batched in each":
            {"backend": "process", "num_collectors": 2, "num_envs": E // 2},
        "2 process collectors of 1 env (the preset before), encoder at batch 1":
            {"backend": "process", "num_collectors": 2, "num_envs": 1},
    }
    try:
        encoder, bc = checkpoints(root, args.task)
        ours: dict[str, list[float]] = {label: [] for label in layouts}
        theirs: list[float] = []
        profile = cProfile.Profile() if args.profile else None
        for i in range(args.repeats):
            for j, (label, layout) in enumerate(layouts.items()):
                ours[label].append(residual_ppo(bc, root / f"ours{i}_{j}", args.frames,
                                                profile if i == 0 and j == 0 else None, **layout))
            theirs.append(sb3_ppo(args.task, encoder, root / f"sb3{i}", args.frames, E))
        every = ", ".join(f"{label.split(',')[0]}: {[round(x) for x in runs]}" for label, runs in ours.items())
        print(f"\n{args.task}, {args.frames} frames, best of {args.repeats} (every run, frames/s: {every}; SB3 "
              f"{[round(x) for x in theirs]})\n")
        print("| learner | envs | collection | frames / s | vs SB3 |\n|---|---|---|---|---|")
        print(f"| SB3 PPO | {E} | one `ParallelEnv` of {E}, encoder in the learner | {max(theirs):.0f} | 1.00x |")
        for label, runs in ours.items():
            envs_total = layouts[label]["num_collectors"] * layouts[label]["num_envs"]
            print(f"| residual PPO (TorchRL) | {envs_total} | {label} | {max(runs):.0f} | "
                  f"{max(runs) / max(theirs):.2f}x |")
        if profile:
            pstats.Stats(profile).sort_stats("cumulative").print_stats(25)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
