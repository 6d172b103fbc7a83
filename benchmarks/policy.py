"""ACT policy throughput on this CPU: behaviour-cloning training samples/s and inference latency, for
each variant of the CPU quick preset.

    python benchmarks/policy.py [--steps 10] [--threads 2]

Batches are synthetic (random images, the dataset's shapes), which costs the same as real ones.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch

from vtrl.policies import VARIANTS, ACTConfig, ACTPolicy
from encoders import load_preset
from vtrl.training.cli import parse_args


def batch_for(cfg: ACTConfig, b: int) -> dict:
    g = torch.Generator().manual_seed(0)
    out = {
        "rgb": torch.randint(0, 256, (b, 64, 64, 3), dtype=torch.uint8, generator=g),
        "tactile_left": torch.randint(0, 256, (b, 32, 32, 3), dtype=torch.uint8, generator=g),
        "tactile_right": torch.randint(0, 256, (b, 32, 32, 3), dtype=torch.uint8, generator=g),
        "proprio": torch.randn(b, cfg.proprio_dim, generator=g),
        "vt_feature": torch.randn(b, cfg.vt_feature_dim, generator=g),
        "action": torch.rand(b, cfg.chunk_size, cfg.action_dim, generator=g) * 2 - 1,
        "action_is_pad": torch.zeros(b, cfg.chunk_size, dtype=torch.bool),
    }
    return {k: v for k, v in out.items() if k in (*cfg.observation_keys, "action", "action_is_pad")}


@dataclass
class Args:
    """How long to time, on how many threads."""

    steps: int = 10
    """Timed training steps per variant."""
    batch_size: int = 32
    """Action chunks per training step."""
    threads: int | None = None
    """torch threads (None: torch's default)."""


def main(args: Args):
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"ACT CPU quick preset, batch {args.batch_size}, torch threads {torch.get_num_threads()}\n")
    print("| variant | parameters | BC training | predict_chunk (1 obs) | select_action, mean over a chunk |")
    print("|---|---|---|---|---|")
    for variant in VARIANTS:
        cfg = load_preset(ACTConfig, "act_cpu_quick", variant=variant)
        torch.manual_seed(0)
        stats = {k: {"mean": torch.zeros(shape[0]), "std": torch.ones(shape[0])} for k, shape in cfg.normalized_keys.items()}
        policy = ACTPolicy(cfg, stats).train()
        opt = policy.make_optimizer()
        batch = batch_for(cfg, args.batch_size)
        policy(batch)[0].backward()
        start = time.perf_counter()
        for _ in range(args.steps):
            loss, _ = policy(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
        train = args.steps * args.batch_size / (time.perf_counter() - start)
        policy.eval()
        obs = {k: v[0] for k, v in batch_for(cfg, 1).items() if k in cfg.observation_keys}
        policy.predict_chunk(obs)
        start = time.perf_counter()
        for _ in range(20):
            policy.predict_chunk(obs)
        chunk_ms = (time.perf_counter() - start) / 20 * 1e3
        policy.reset()
        start = time.perf_counter()
        for _ in range(cfg.n_action_steps * 4):
            policy.select_action(obs)
        select_ms = (time.perf_counter() - start) / (cfg.n_action_steps * 4) * 1e3
        params = sum(p.numel() for p in policy.parameters()) / 1e6
        print(f"| {variant} | {params:.2f} M | {train:,.0f} samples/s | {chunk_ms:.1f} ms | {select_ms:.2f} ms |", flush=True)


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
