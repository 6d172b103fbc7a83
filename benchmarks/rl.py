"""Environment steps/s of the residual PPO loop against Stable-Baselines3 PPO, side by side in one run.

    python benchmarks/rl.py [--frames 4096] [--repeats 2] [--task LiftBottle] [--profile]

Both learn on the same task, observation and number of envs, through the same env stack
(``make_rl_env``: a 2-worker ``ParallelEnv`` with the VT-MUSE transform on the batched side), for the
same number of frames, collection and updates together, with one learner thread each:

* residual PPO (``recipes/rl.py``: TorchRL ``Collector``, ``GAE``, ``ClipPPOLoss``), which also runs the
  frozen ACT base policy in the env (``BaseActionTransform``, one chunk per 20 steps);
* SB3 PPO (``recipes/sb3_baseline.py``: SB3's ``PPO`` on ``TorchRLVecEnv``), no base policy;
* residual PPO again with TorchRL's multi-process collectors (``backend="process"``): 2 collector processes
  of 1 env each, each running its env, the encoder and the base policy; the learner waits for both.

Both use 1024-frame rollouts, minibatches of 256 and 4 epochs. The encoder and ACT are the CPU quick
presets' architectures with random weights (their cost does not depend on the weights); evaluations are
off. Runs alternate (ours, ours with process collectors, SB3, ours, ...) and each side's best run counts. ``--profile`` prints
the residual loop's top functions (cProfile, cumulative time) after the table. Prints Markdown.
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

ENV = {"image_size": 64, "tactile_shape": [32, 32]}
#: TorchRL's multi-process collection: 2 collectors of 1 env, each running the env, encoder and base policy.
PROCESS = {"backend": "process", "num_collectors": 2, "num_envs": 1}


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


def sb3_ppo(task: str, encoder: str, out: Path, frames: int) -> float:
    tic = time.perf_counter()
    sb3_baseline.main(load_preset(sb3_baseline.Args, "sb3_cpu_quick", base={
        "task": task, "encoder": encoder, "out": str(out), "frames": frames, **ENV}, num_envs=2))
    return frames / (time.perf_counter() - tic)


@dataclass
class Args:
    """What to train on, for how long."""

    task: Literal[tuple(envs.TASKS)] = "LiftBottle"
    frames: int = 4096
    """Frames of each training run."""
    repeats: int = 2
    """Runs of each learner; the best counts."""
    profile: bool = False
    """Print the residual loop's top functions (cProfile) after the table."""


def main(args: Args):
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp(prefix="vtrl-bench-rl-"))
    try:
        encoder, bc = checkpoints(root, args.task)
        ours, ours_process, theirs = [], [], []
        profile = cProfile.Profile() if args.profile else None
        for i in range(args.repeats):
            ours.append(residual_ppo(bc, root / f"ours{i}", args.frames, profile if i == 0 else None))
            ours_process.append(residual_ppo(bc, root / f"process{i}", args.frames, **PROCESS))
            theirs.append(sb3_ppo(args.task, encoder, root / f"sb3{i}", args.frames))
        print(f"\n{args.task}, {args.frames} frames, 2 envs, best of {args.repeats} (every run, frames/s: ours "
              f"{[round(x) for x in ours]}, ours with process collectors {[round(x) for x in ours_process]}, "
              f"SB3 {[round(x) for x in theirs]})\n")
        print("| learner | collection | frames / s | vs SB3 |\n|---|---|---|---|")
        print(f"| SB3 PPO | ParallelEnv of 2, encoder in the learner | {max(theirs):.0f} | 1.00x |")
        print(f"| residual PPO (TorchRL) | ParallelEnv of 2, encoder in the learner | {max(ours):.0f} | "
              f"{max(ours) / max(theirs):.2f}x |")
        print(f"| residual PPO (TorchRL) | 2 process collectors of 1 env, encoder in each | {max(ours_process):.0f} | "
              f"{max(ours_process) / max(theirs):.2f}x |")
        if profile:
            pstats.Stats(profile).sort_stats("cumulative").print_stats(25)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
