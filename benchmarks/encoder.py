"""VT-MUSE encoder throughput on this CPU: training samples/s of both stages, the share of a step spent
waiting for data, inference time for 8 windows, parameter counts, and what the token whitening adds to
``encode_tokens`` (the transform's per-step call), against the same encoder without it, alternated in one run.

    python benchmarks/encoder.py [--data DATASET] [--encoder-preset encoder_cpu_quick] [--steps 10]

Without ``--data`` a small dataset is collected first (LiftBottle and InsertHole, 6 episodes each).
"""

from __future__ import annotations

import copy
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from encoders import (VTMuseConfig, build_stage1, load_encoder, load_preset, save_model, stage1_loss, stage2_from_stage1,
                      stage2_loss)
from vtrl.data import CollectConfig, WindowLoader, collect, open_dataset
from vtrl.training.cli import parse_args


def count(model) -> tuple[int, int]:
    return sum(p.numel() for p in model.parameters()), sum(p.numel() for p in model.parameters() if p.requires_grad)


def train_rate(model, loss_fn, loader, steps: int) -> tuple[float, float]:
    """(windows/s, fraction of the step spent waiting for the batch)."""
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    loss_fn(model, next(loader))[0].backward()  # warm-up
    wait = compute = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        batch = next(loader)
        t1 = time.perf_counter()
        loss, _ = loss_fn(model, batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        wait, compute = wait + t1 - t0, compute + time.perf_counter() - t1
    return steps * loader.batch_size / (wait + compute), wait / (wait + compute)


@dataclass
class Args:
    """Which encoder to time, on which data."""

    data: str | None = None
    """Dataset folder (None: collect a small one first)."""
    encoder_preset: str = "encoder_cpu_quick"
    """Encoder preset (recipes/configs/<name>.toml)."""
    steps: int = 10
    """Timed optimiser steps per stage."""
    batch_size: int = 32
    """Windows per step."""


def tokens_call_ms(encoders: dict, cfg, batch_size: int, calls: int = 100, rounds: int = 20) -> dict:
    """Best-of-``rounds`` ms per ``encode_tokens`` call of each encoder, the encoders alternated round by round."""
    g = torch.Generator().manual_seed(0)
    v, h = (torch.randn(batch_size, cfg.window_length, cfg.token_dim, generator=g) for _ in range(2))
    task = torch.zeros(batch_size, dtype=torch.int64)
    best = {name: float("inf") for name in encoders}
    with torch.inference_mode():
        for _ in range(rounds):
            for name, encoder in encoders.items():
                encoder.encode_tokens(v, h, task)
                start = time.perf_counter()
                for _ in range(calls):
                    encoder.encode_tokens(v, h, task)
                best[name] = min(best[name], (time.perf_counter() - start) / calls * 1e3)
    return best


def main(args: Args):
    tmp = Path(tempfile.mkdtemp())
    data = args.data or collect(CollectConfig(tasks=["LiftBottle", "InsertHole"], episodes=6, out=str(tmp / "data"),
                                              bc_per_task=1, heldout_per_task=1), progress=False)
    ds = open_dataset(data)
    cfg = load_preset(VTMuseConfig, args.encoder_preset)
    loader = WindowLoader(ds, ds.rows(), cfg.window_length, cfg.stride, args.batch_size)
    torch.manual_seed(0)
    stage1 = build_stage1(cfg).train()
    s1_rate, s1_wait = train_rate(stage1, stage1_loss, loader, args.steps)
    save_model(tmp / "s1", stage1, cfg, 1)
    stage2 = stage2_from_stage1(tmp / "s1").train()
    s2_rate, s2_wait = train_rate(stage2, stage2_loss, loader, args.steps)
    save_model(tmp / "s2", stage2, cfg, 2)
    encoder = load_encoder(tmp / "s2")
    window = WindowLoader(ds, ds.rows(), cfg.window_length, cfg.stride, 8)
    batch = next(window)
    with torch.no_grad():
        encoder.encode(batch)
        start = time.perf_counter()
        for _ in range(20):
            encoder.encode(batch)
        infer = (time.perf_counter() - start) / 20
    plain = copy.deepcopy(encoder)  # the paper's encoder: the tokens as they are
    plain.whiten_visual = plain.whiten_tactile = torch.nn.Identity()
    whitening = {n: tokens_call_ms({"whitened": encoder, "plain": plain}, cfg, n) for n in (1, 2)}
    print(f"preset {args.encoder_preset}, batch {args.batch_size}, torch threads {torch.get_num_threads()}\n")
    print("| measure | value |\n|---|---|")
    print(f"| Stage I training | {s1_rate:,.1f} windows/s (data wait {s1_wait:.1%} of the step) |")
    print(f"| Stage II training | {s2_rate:,.1f} windows/s (data wait {s2_wait:.1%} of the step) |")
    print(f"| encoder inference, 8 windows | {infer * 1e3:,.1f} ms |")
    for n, ms in whitening.items():
        print(f"| encode_tokens, batch {n}: whitened / without | {ms['whitened']:.2f} / {ms['plain']:.2f} ms "
              f"({ms['whitened'] / ms['plain']:.2f}x) |")
    print(f"| parameters: Stage I | {count(stage1)[0] / 1e6:.2f} M |")
    print(f"| parameters: Stage II (trainable) | {count(stage2)[0] / 1e6:.2f} M ({count(stage2)[1] / 1e6:.2f} M) |")
    print(f"| parameters: deployable encoder | {count(encoder)[0] / 1e6:.2f} M |")


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
