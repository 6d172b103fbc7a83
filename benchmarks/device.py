"""The device path on the CPU: ``torch.compile`` and bf16 autocast against eager float32, side by side in one run.

    python benchmarks/device.py [--threads 1] [--steps 10] [--repeats 3] [--workloads transform bc]

Two workloads, each in four modes (eager or compiled, float32 or bf16 autocast: ``vtrl.training.device``), on
copies of the same random weights:

* transform step: ``VTMuseTransform`` as an env calls it (``_call``) on 2 envs' random frames, the CPU quick
  encoder preset (64x64 RGB, 48x36 tactile); ``compile`` compiles its frame ViTs, as ``--compile`` does;
* BC step: an ``act-vt-muse`` training step (forward, backward, AdamW) on a batch of 32 of the CPU quick ACT
  preset (``benchmarks/policy.py``'s synthetic batch); ``compile`` compiles the policy, as ``recipes/bc.py`` does.

The modes take turns within each repeat (so a change in the machine's load hits them alike); the best repeat
counts. The set-up and first calls, which compile, are timed apart. Prints Markdown: ms per step and the ratio to eager
float32 (below 1: faster).
"""

from __future__ import annotations

import copy
import runpy
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import vtrl  # noqa: F401  (first: ``envs`` sets MUJOCO_GL before torchrl imports mujoco)
import torch
from tensordict import TensorDict

from encoders import VTMuseConfig, VTMuseEncoder, load_preset
from vtrl.policies import ACTConfig, ACTPolicy
from vtrl.training.cli import parse_args
from vtrl.training.device import autocast, compile_modules
from vtrl.transforms import VTMuseTransform

#: (compiled, amp) per mode, the reference first.
MODES = {"eager float32": (False, "none"), "compiled float32": (True, "none"), "eager bf16": (False, "bf16"),
         "compiled bf16": (True, "bf16")}
batch_for = runpy.run_path(str(Path(__file__).with_name("policy.py")))["batch_for"]


def frames(cfg: VTMuseConfig, envs: int, seed: int) -> TensorDict:
    """Random uint8 frames of ``envs`` envs (the encoder's cost does not depend on their content)."""
    g = torch.Generator().manual_seed(seed)
    shapes = {"rgb": (cfg.image_size, cfg.image_size, 3), "tactile_left": (*cfg.tactile_size, 3),
              "tactile_right": (*cfg.tactile_size, 3)}
    return TensorDict({k: torch.randint(0, 256, (envs, *s), dtype=torch.uint8, generator=g) for k, s in
                       shapes.items()}, batch_size=[envs])


def transform_step(encoder: VTMuseEncoder, compiled: bool, amp: str, envs: int = 2):
    """A transform of a copy of ``encoder`` after its reset, and one env step of it."""
    transform = VTMuseTransform(copy.deepcopy(encoder), amp=amp, compile=compiled)
    first = frames(encoder.cfg, envs, 0)
    transform._reset(first.empty(), first)
    step = frames(encoder.cfg, envs, 1)
    return lambda: transform._call(step.clone())


def bc_step(policy: ACTPolicy, compiled: bool, amp: str, batch_size: int):
    """One training step of a copy of ``policy``, as recipes/bc.py runs it."""
    policy = copy.deepcopy(policy)
    optimizer = policy.make_optimizer()
    compile_modules(compiled, policy)
    batch = batch_for(policy.config, batch_size)

    def step():
        with autocast("cpu", amp):
            loss, _ = policy(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    return step


@dataclass
class Args:
    """How long to time, on how many threads."""

    steps: int = 10
    """Timed steps per mode and repeat."""
    repeats: int = 3
    """Rounds of all modes; the best counts."""
    batch_size: int = 32
    """BC batch."""
    threads: int = 1
    """torch intra-op threads."""
    workloads: tuple[Literal["transform", "bc"], ...] = ("transform", "bc")
    """Which workloads to time."""


def main(args: Args):
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    encoder = VTMuseEncoder(load_preset(VTMuseConfig, "encoder_cpu_quick")).eval().requires_grad_(False)
    cfg = load_preset(ACTConfig, "act_cpu_quick", variant="act-vt-muse")
    stats = {k: {"mean": torch.zeros(s[0]), "std": torch.ones(s[0])} for k, s in cfg.normalized_keys.items()}
    policy = ACTPolicy(cfg, stats).train()
    workloads = {"transform": ("transform step (2 envs)", lambda c, a: transform_step(encoder, c, a)),
                 "bc": (f"BC step (act-vt-muse, batch {args.batch_size})",
                        lambda c, a: bc_step(policy, c, a, args.batch_size))}
    rows = []
    for name, build in (workloads[w] for w in args.workloads):
        steps, first = {}, {}
        for mode, (compiled, amp) in MODES.items():
            start = time.perf_counter()
            steps[mode] = build(compiled, amp)  # the transform's reset: its first encoder call
            steps[mode]()  # compiles when compiled
            steps[mode]()  # a second shape-alike call: some graphs compile again on it
            first[mode] = time.perf_counter() - start
        best = dict.fromkeys(MODES, float("inf"))
        for _ in range(args.repeats):
            for mode, step in steps.items():
                start = time.perf_counter()
                for _ in range(args.steps):
                    step()
                best[mode] = min(best[mode], (time.perf_counter() - start) / args.steps * 1e3)
        reference = best["eager float32"]
        rows += [f"| {name} | {mode} | {best[mode]:.1f} | {best[mode] / reference:.2f} | {first[mode]:.1f} |"
                 for mode in MODES]
    header = ["| workload | mode | ms / step | ratio to eager float32 | set-up and first calls (s) |",
              "|---|---|---|---|---|"]
    print(f"CPU, torch {torch.__version__}, {args.threads} torch thread(s), {args.steps} steps x best of "
          f"{args.repeats}, modes interleaved\n\n" + "\n".join(header + rows))


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
