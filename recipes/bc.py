"""Behaviour-clone an ACT policy on a task's demonstration split.

    python -m recipes.bc --variant act-vision --task InsertHole --data data/demos --out runs/bc_vision
    python -m recipes.bc --variant act-vt-muse --task InsertHole --data data/demos \\
        --encoder runs/enc2/checkpoint --out runs/bc_vtmuse

Trains on the task's ``bc`` split (the first ``bc_per_task`` successful episodes, 50 by default).
The statistics of that split (per dimension for proprio, actions and the VT-MUSE feature, per channel
for the images) are stored with the policy, which standardises every input with them. ``act-vt-muse`` reads
the frozen encoder's feature of the window ending at each sample, computed once before training.
Every ``val_every`` steps it logs ``val/l1_loss``, the acting policy's loss on the ``heldout`` split.
Writes ``<out>/checkpoint/`` (the policy; the same command resumes from it after a kill, losing at
most ``ckpt_every`` steps), ``<out>/run.json`` and ``<out>/logs/``. ``--encoder`` takes the encoder's
checkpoint or its pretraining run folder.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import torch
from tqdm import tqdm

from encoders import ENCODER_KINDS, find_checkpoint, load_encoder
from encoders.presets import load_preset
from vtrl.bc import load_training_state, normalization_stats, save_training_state, validation_l1, vt_features
from vtrl.data import ChunkLoader, open_dataset
from vtrl.policies import VARIANTS, ACTConfig, ACTPolicy
from vtrl.run_info import RunInfo
from vtrl.run_lock import locks_out
from vtrl.training.cli import TorchArgs, parse_args, torch_device
from vtrl.training.device import autocast, compile_modules
from vtrl.training.logging import make_logger
from vtrl.transforms import encoder_task_id


@dataclass
class Args(TorchArgs):
    """Behaviour cloning of one ACT variant on one task (the network's own settings live in the ACT preset)."""

    variant: Literal[VARIANTS]
    """The ACT variant."""
    task: str
    """The task whose ``bc`` split is cloned."""
    data: str
    """Dataset folder (recipes/collect.py)."""
    out: str
    """Run folder."""
    encoder: str | None = None
    """VT-MUSE encoder checkpoint or pretraining run folder (act-vt-muse only)."""
    preset: str = "bc_cpu_quick"
    """Training preset (``recipes/configs/<name>.toml``) or path; the flags override it."""
    act_preset: str = "act_cpu_quick"
    """ACT preset (``recipes/configs/<name>.toml``) or path."""
    steps: int = 1200
    """Optimiser steps (resumes count)."""
    batch_size: int = 32
    """Action chunks per step."""
    grad_clip: float = 10.0
    """Gradient-norm clip (ACT's)."""
    ckpt_every: int = 200
    """Checkpoint period in steps: a kill loses at most this many."""
    log_every: int = 20
    """Logging period in steps."""
    val_every: int = 200
    """Validation period in steps: ``val/l1_loss``, the L1 of the acting policy (z = 0, no dropout) on the
    task's ``heldout`` split (skipped if the dataset has none; 0: never)."""
    seed: int = 0
    """Seed of the initial weights, the sampler and dropout."""


@locks_out
def main(args: Args) -> Path:
    # ---------------------------------------------------------------- config
    device = torch_device(args)
    cfg = load_preset(ACTConfig, args.act_preset, variant=args.variant)
    if cfg.uses_vt_memory != (args.encoder is not None):
        raise SystemExit(f"--encoder is {'required' if cfg.uses_vt_memory else 'only for act-vt-muse'} with "
                         f"--variant {args.variant}: {'pass the encoder folder' if cfg.uses_vt_memory else 'drop it'}")
    out, ckpt_dir = Path(args.out), Path(args.out) / "checkpoint"
    encoder_dir = str(find_checkpoint(args.encoder, ENCODER_KINDS).resolve()) if args.encoder else None

    # ---------------------------------------------------------------- data
    ds = open_dataset(args.data, verify="full")  # every file's sha256: about 1 s per 400 MB, against minutes of training
    ds.require([k for k in cfg.observation_keys if k != "vt_feature"], f"--variant {args.variant}")
    # The action and proprio sizes are the data's (a preset's 7-D actions would not fit joint-space data).
    cfg = dataclasses.replace(cfg, action_dim=ds.features["action"]["shape"][0],
                              proprio_dim=ds.features["proprio"]["shape"][0])
    rows = ds.rows(args.task, "bc")
    if rows.numel() == 0:
        raise SystemExit(f"{args.data} has no behaviour-cloning episodes of {args.task}")
    val_rows = ds.rows(args.task, "heldout") if args.val_every else torch.zeros(0, dtype=torch.int64)
    features = val_features = None
    if cfg.uses_vt_memory:
        encoder = load_encoder(encoder_dir)
        # The feature's size is the encoder's: mu_p's latent_dim, or the token width of a "Stage I only" encoder.
        cfg = dataclasses.replace(cfg, vt_feature_dim=encoder.feature_dim)
        task_id = encoder_task_id(encoder_dir, args.task)
        features = vt_features(ds, rows, encoder, task_id)  # (N_bc, D)
        val_features = vt_features(ds, val_rows, encoder, task_id) if len(val_rows) else None  # (N_val, D)
        position = torch.full((len(ds),), -1, dtype=torch.int64)
        position[rows] = torch.arange(len(rows))
    stats = normalization_stats(ds, rows, tuple(cfg.normalized_keys), vt_feature=features)
    loader = ChunkLoader(ds, rows, cfg.chunk_size, args.batch_size, seed=args.seed,
                         keys=tuple(k for k in cfg.observation_keys if k != "vt_feature"))
    run = RunInfo(stage="bc", seed=args.seed, settings=asdict(args), task=args.task, variant=args.variant,
                  data=str(Path(args.data).resolve()), encoder=encoder_dir,
                  # The observation sizes the policy is trained on: evaluation builds its envs with them.
                  env={"image_size": ds.features["rgb"]["shape"][0],
                       **({"tactile_shape": ds.features["tactile_left"]["shape"][:2]} if "tactile_left" in ds.features else {})},
                  derived={"bc_episodes": len(ds.episodes(args.task, "bc")), "bc_rows": int(rows.numel())})

    # ---------------------------------------------------------------- model (or resume)
    torch.manual_seed(args.seed)
    start = 0
    if ckpt_dir.exists():
        policy = ACTPolicy.from_pretrained(ckpt_dir, expected_config=cfg).to(device).train()
        optimizer = policy.make_optimizer()
        trainer = load_training_state(ckpt_dir, optimizer)
        start = trainer["step"]
        loader.sampler.load_state_dict({"generator": torch.tensor(trainer["sampler"], dtype=torch.uint8)})
        torch.set_rng_state(torch.tensor(trainer["torch_rng"], dtype=torch.uint8))
    else:
        policy = ACTPolicy(cfg, stats).to(device).train()
        optimizer = policy.make_optimizer()
    compile_modules(args.compile, policy)  # in place: the checkpoint's keys are unchanged
    logger = make_logger(args.logger, out / "logs", f"bc_{args.variant}")
    run = dataclasses.replace(run, resumed_at=start)
    run.write(out)
    print(f"{args.variant} on {args.task}: {run.derived['bc_episodes']} episodes, {run.derived['bc_rows']} steps; "
          f"from step {start} of {args.steps}")

    # ---------------------------------------------------------------- loop
    bar = tqdm(range(start, args.steps), initial=start, total=args.steps, desc=f"bc {args.variant}")
    tic = time.perf_counter()
    for step in bar:
        batch = next(loader)
        if features is not None:
            batch["vt_feature"] = features[position[batch["index"]]]  # (B, D)
        batch = batch.to(device)
        with autocast(device, args.amp):
            loss, logs = policy(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), args.grad_clip)
        optimizer.step()
        if (step + 1) % args.log_every == 0:
            for key, value in logs.items():
                logger.log_scalar(f"train/{key}", value, step=step + 1)
            logger.log_scalar("train/grad_norm", float(grad_norm), step=step + 1)
            logger.log_scalar("perf/samples_per_second", args.log_every * args.batch_size / (time.perf_counter() - tic), step=step + 1)
            tic = time.perf_counter()
            bar.set_postfix(loss=f"{logs['loss']:.3f}")
        if len(val_rows) and ((step + 1) % args.val_every == 0 or step + 1 == args.steps):
            logger.log_scalar("val/l1_loss", validation_l1(policy, ds, val_rows, val_features), step=step + 1)
        if (step + 1) % args.ckpt_every == 0 or step + 1 == args.steps:
            trainer = {"step": step + 1, "sampler": loader.sampler.generator.get_state().tolist(),
                       "torch_rng": torch.get_rng_state().tolist()}
            save_training_state(ckpt_dir, policy.eval(), optimizer, run, trainer)
            policy.train()
    logger.close()
    print(f"policy: {ckpt_dir}")
    return ckpt_dir


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
