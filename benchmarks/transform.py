"""Per-step cost of ``VTMuseTransform`` (per-frame token cache) against naive re-encoding of the whole
L-frame window at every step, on the same recorded frames, for one env and a batch of 2.

    python benchmarks/transform.py [--encoder-preset encoder_cpu_quick] [--steps 30] [--repeats 3] [--threads 2]

Frames come from a random-action rollout of LiftBottle at the env's default sizes (64x64 RGB, 32x32
tactile). The encoder is the preset's architecture with random weights (its cost does not depend on the
weights). Both paths run on the recorded steps without the env, so the times are the encoder's alone:

* cached: ``VTMuseTransform`` as an env calls it, a reset then one step per frame: each frame through both
  ViTs once, then ``encode_tokens`` on the window of cached tokens;
* naive: a frame history kept outside the encoder and ``encoder.encode(window)`` at every step, which runs
  the visual ViT on the L-K visible slots and the tactile ViT on all L slots.

ViT frames are counted by forward hooks on the encoder's two ViTs (``FrameEncodingCounter``); times are
the best of ``--repeats`` runs, in ms per env step (all envs of the batch together). Prints Markdown.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import vtrl  # noqa: F401  (first: ``envs`` sets MUJOCO_GL before torchrl imports mujoco)
import torch
from tensordict import TensorDict
from torchrl.envs import SerialEnv

from encoders import VTMuseConfig, VTMuseEncoder, load_preset
from vtrl.data.samplers import window_rows
from vtrl.rl.env import make_task_env
from vtrl.training.cli import parse_args
from vtrl.transforms import FrameEncodingCounter, VTMuseTransform

FRAME_KEYS = ("rgb", "tactile_left", "tactile_right")


make_env = functools.partial(make_task_env, "LiftBottle")


def record(num_envs: int, steps: int) -> TensorDict:
    """A random-action rollout (B, T) of ``num_envs`` envs, B = 1 for a single env."""
    env = make_env() if num_envs == 1 else SerialEnv(num_envs, make_env)
    env.set_seed(0)
    td = env.rollout(steps, break_when_any_done=False)
    env.close()
    return td if num_envs > 1 else td[None]


def cached(encoder: VTMuseEncoder, td: TensorDict) -> None:
    """The transform's reset and step paths, as ``TransformedEnv`` calls them, on the recorded frames."""
    transform = VTMuseTransform(encoder)
    first = td[:, 0].select(*FRAME_KEYS)  # (B,)
    transform._reset(first.empty(), first)
    for t in range(td.shape[1]):
        transform._call(td[:, t]["next"].select(*FRAME_KEYS))


def naive(encoder: VTMuseEncoder, td: TensorDict) -> None:
    """Raw frames kept per env, the whole window through ``encode`` at every step (the window rule of the
    transform and the training sampler, ``window_rows``)."""
    cfg = encoder.cfg
    frames = {k: torch.cat([td[k][:, :1], td["next", k]], dim=1) for k in FRAME_KEYS}  # (B, T+1, ...)
    task = torch.zeros(td.shape[0], dtype=torch.long)
    for t in torch.arange(td.shape[1] + 1):
        slots = window_rows(t, torch.zeros_like(t), cfg.window_length, cfg.stride)  # (L,)
        encoder.encode({**{k: frames[k][:, slots] for k in FRAME_KEYS}, "task_id": task})  # (B, Z)


def measure(path, encoder: VTMuseEncoder, td: TensorDict, repeats: int) -> tuple[float, float, float]:
    """(visual ViT frames per step, tactile ViT frames per step, best ms per step) over T+1 observations."""
    path(encoder, td[:, :2])  # warm-up
    steps = td.shape[1] + 1  # the reset observation + T steps
    with FrameEncodingCounter(encoder) as count:
        path(encoder, td)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        path(encoder, td)
        best = min(best, time.perf_counter() - start)
    return count.visual / steps, count.tactile / steps, best / steps * 1e3


@dataclass
class Args:
    """Which encoder to time, over how many steps."""

    encoder_preset: str = "encoder_cpu_quick"
    """Encoder preset (recipes/configs/<name>.toml)."""
    steps: int = 30
    """Recorded steps after the reset."""
    repeats: int = 3
    """Timed runs of each path; the best counts."""
    threads: int = torch.get_num_threads()
    """torch intra-op threads."""


def main(args: Args):
    cfg = load_preset(VTMuseConfig, args.encoder_preset)
    torch.manual_seed(0)
    encoder = VTMuseEncoder(cfg).eval().requires_grad_(False)
    rows = []
    for num_envs in (1, 2):
        td = record(num_envs, args.steps)
        torch.set_num_threads(args.threads)  # a batched env's close() changes the count
        results = {name: measure(path, encoder, td, args.repeats) for name, path in (("naive", naive),
                                                                                     ("cached", cached))}
        for name, (visual, tactile, ms) in results.items():
            speedup = results["naive"][2] / ms
            rows.append(f"| {num_envs} | {name} | {visual:.2f} | {tactile:.2f} | {ms:.2f} | {speedup:.2f}x |")
    print(f"preset {args.encoder_preset} (L={cfg.window_length}, s={cfg.stride}, K={cfg.num_masked}, "
          f"{cfg.image_size}x{cfg.image_size} RGB, {cfg.tactile_size[0]}x{cfg.tactile_size[1]} tactile), "
          f"{args.steps} steps + reset, best of {args.repeats}, torch threads {args.threads}\n")
    print("| envs | path | visual ViT frames / step | tactile ViT frames / step | ms / step | speed-up |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
