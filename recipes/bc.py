"""Behaviour-clone an ACT policy on a task's demonstration split.

    python -m recipes.bc --policy act-vision --task InsertHole --data data/demos --out runs/bc_vision
    python -m recipes.bc --policy act-vt-muse --task InsertHole --data data/demos \\
        --encoder runs/enc2/checkpoint --out runs/bc_vtmuse

Trains on the task's ``bc`` split (the first ``bc_per_task`` successful episodes, 50 by default).
The statistics of that split (per dimension for proprio, actions and the VT-MUSE feature, per channel
for the images) are stored with the policy, which standardises every input with them. ``act-vt-muse`` reads
the frozen encoder's feature of the window ending at each sample, computed once before training.
Writes ``<out>/checkpoint/`` (the policy; the same command resumes from it after a kill, losing at
most ``ckpt_every`` steps), ``<out>/run.json`` and ``<out>/logs/``. ``--encoder`` takes the encoder's
checkpoint or its pretraining run folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from encoders import ENCODER_KINDS, find_checkpoint, load_encoder
from vtrl.bc import load_training_state, normalization_stats, save_training_state, vt_features
from vtrl.data import ChunkLoader, open_dataset
from vtrl.policies import VARIANTS, ACTConfig, ACTPolicy
from vtrl.run_info import RunInfo
from vtrl.training.logging import make_logger
from vtrl.transforms import encoder_task_id
from encoders.presets import load_preset


@dataclass
class BCConfig:
    """Training settings (the network's own settings live in the ACT preset)."""

    policy: str = "act_cpu_quick"
    """ACT preset (``recipes/configs/<name>.toml``) or path."""
    steps: int = 1200
    batch_size: int = 32
    grad_clip: float = 10.0
    ckpt_every: int = 200
    """Checkpoint period in steps: a kill loses at most this many."""
    log_every: int = 20


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True, choices=VARIANTS)
    parser.add_argument("--task", required=True)
    parser.add_argument("--data", required=True, help="dataset folder (recipes/collect.py)")
    parser.add_argument("--encoder", default=None, help="VT-MUSE encoder checkpoint or run folder (act-vt-muse only)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--preset", default="bc_cpu_quick")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--ckpt-every", type=int, default=None)
    parser.add_argument("--logger", default="csv", choices=("csv", "tensorboard"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = parser.parse_args(argv)

    # ---------------------------------------------------------------- config
    train = load_preset(BCConfig, args.preset, steps=args.steps, batch_size=args.batch_size, ckpt_every=args.ckpt_every)
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = load_preset(ACTConfig, train.policy, variant=args.policy)
    if cfg.uses_vt_memory != (args.encoder is not None):
        parser.error(f"--encoder is {'required' if cfg.uses_vt_memory else 'only for act-vt-muse'} with --policy {args.policy}")
    out, ckpt_dir = Path(args.out), Path(args.out) / "checkpoint"
    encoder_dir = str(find_checkpoint(args.encoder, ENCODER_KINDS).resolve()) if args.encoder else None

    # ---------------------------------------------------------------- data
    ds = open_dataset(args.data)
    rows = ds.rows(args.task, "bc")
    if rows.numel() == 0:
        raise SystemExit(f"{args.data} has no behaviour-cloning episodes of {args.task}")
    features = None
    if cfg.uses_vt_memory:
        encoder = load_encoder(encoder_dir)
        if encoder.feature_dim != cfg.vt_feature_dim:
            raise SystemExit(f"the encoder gives {encoder.feature_dim}-d features, the ACT preset expects "
                             f"vt_feature_dim={cfg.vt_feature_dim}: set vt_feature_dim in the preset")
        features = vt_features(ds, rows, encoder, encoder_task_id(encoder_dir, args.task))  # (N_bc, D)
        position = torch.full((len(ds),), -1, dtype=torch.int64)
        position[rows] = torch.arange(len(rows))
    stats = normalization_stats(ds, rows, tuple(cfg.normalized_keys), vt_feature=features)
    loader = ChunkLoader(ds, rows, cfg.chunk_size, train.batch_size, seed=args.seed,
                         keys=tuple(k for k in cfg.observation_keys if k != "vt_feature"))
    run = RunInfo(stage="bc", seed=args.seed, settings=asdict(train), task=args.task, variant=args.policy,
                  data=str(Path(args.data).resolve()), encoder=encoder_dir,
                  # The observation sizes the policy is trained on: evaluation builds its envs with them.
                  env={"image_size": ds.meta["keys"]["rgb"]["shape"][0],
                       "tactile_shape": ds.meta["keys"]["tactile_left"]["shape"][:2]},
                  derived={"bc_episodes": len(ds.episodes(args.task, "bc")), "bc_rows": int(rows.numel())})

    # ---------------------------------------------------------------- model (or resume)
    torch.manual_seed(args.seed)
    start = 0
    if ckpt_dir.exists():
        policy = ACTPolicy.from_pretrained(ckpt_dir, expected_config=cfg).train()
        optimizer = policy.make_optimizer()
        trainer = load_training_state(ckpt_dir, optimizer)
        start = trainer["step"]
        loader.sampler.load_state_dict({"generator": torch.tensor(trainer["sampler"], dtype=torch.uint8)})
        torch.set_rng_state(torch.tensor(trainer["torch_rng"], dtype=torch.uint8))
    else:
        policy = ACTPolicy(cfg, stats).train()
        optimizer = policy.make_optimizer()
    logger = make_logger(args.logger, out / "logs", f"bc_{args.policy}")
    run = dataclasses.replace(run, resumed_at=start)
    run.write(out)
    print(f"{args.policy} on {args.task}: {run.derived['bc_episodes']} episodes, {run.derived['bc_rows']} steps; "
          f"from step {start} of {train.steps}")

    # ---------------------------------------------------------------- loop
    bar = tqdm(range(start, train.steps), initial=start, total=train.steps, desc=f"bc {args.policy}")
    tic = time.perf_counter()
    for step in bar:
        batch = next(loader)
        if features is not None:
            batch["vt_feature"] = features[position[batch["index"]]]  # (B, D)
        loss, logs = policy(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), train.grad_clip)
        optimizer.step()
        if (step + 1) % train.log_every == 0:
            for key, value in logs.items():
                logger.log_scalar(f"train/{key}", value, step=step + 1)
            logger.log_scalar("train/grad_norm", float(grad_norm), step=step + 1)
            logger.log_scalar("perf/samples_per_second", train.log_every * train.batch_size / (time.perf_counter() - tic), step=step + 1)
            tic = time.perf_counter()
            bar.set_postfix(loss=f"{logs['loss']:.3f}")
        if (step + 1) % train.ckpt_every == 0 or step + 1 == train.steps:
            trainer = {"step": step + 1, "sampler": loader.sampler.generator.get_state().tolist(),
                       "torch_rng": torch.get_rng_state().tolist()}
            save_training_state(ckpt_dir, policy.eval(), optimizer, run, trainer)
            policy.train()
    print(f"policy: {ckpt_dir}")
    return ckpt_dir


if __name__ == "__main__":
    main()
