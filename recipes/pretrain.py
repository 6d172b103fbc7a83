"""Pretrain the VT-MUSE encoder, one stage per run (Stage II starts from a Stage I checkpoint).

    python -m recipes.pretrain --stage 1 --data data/demos --out runs/enc1
    python -m recipes.pretrain --stage 2 --data data/demos --encoder runs/enc1 --out runs/enc2
    torchrun --nproc_per_node 2 -m recipes.pretrain --stage 1 ...    # data parallel, gathered negatives

Writes ``<out>/checkpoint/`` (a checkpoint folder, ``encoders.save_model``, with the dataset's task list,
which ``task_id`` indexes, and the optimiser and trainer state: the same command resumes from it after a
kill, losing at most ``ckpt_every`` steps), ``<out>/run.json``, ``<out>/logs/`` (CSV metrics),
and for Stage II ``<out>/diagnostics.json`` (PSNR/SSIM/MSE of the masked frames and MSE of the depth
changes on held-out windows, z = mu_p, and the collapse diagnostics below) and ``<out>/latents_pca.png``.

Stage II also watches for a collapsed latent (``encoders.latent_diagnostics``): every ``log_every`` steps,
on one fixed held-out batch, the per-dimension std of mu_p (and its ratio to mean |mu_p|), the KL per
dimension and the active units (Burda et al.) go to the log (``heldout/*``) and the progress bar;
the final summary gives them over all ``eval_batches`` held-out batches.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import torch
from tqdm import tqdm

from encoders import (
    STAGE_KINDS, Stage1Model, VTMuseConfig, build_stage1, find_checkpoint, fit_token_whitening, latent_diagnostics,
    load_encoder, load_model, load_optimizer, load_weights, prior_fit_loss, read_model, save_model, stage1_loss,
    stage2_from_stage1, stage2_loss,
)
from vtrl.data import WindowLoader, open_dataset
from vtrl.diagnostics import latent_projection, reconstruction_metrics
from vtrl.run_info import RunInfo
from encoders.atomic import write_atomic
from encoders.presets import load_preset
from vtrl.run_lock import locks_out
from vtrl.training.cli import TorchArgs, parse_args, torch_device
from vtrl.training.device import autocast, compile_modules
from vtrl.training.distributed import close_world, init_world
from vtrl.training.logging import make_logger
from vtrl.training.schedule import warmup_cosine


#: The paper's ablations of the objectives (its Tables 3-4) as encoder-config overrides; its window ablation
#: (Table 5) is ``window_length``.
ABLATIONS = {
    "none": {},
    "no-temporal-contrast": {"temporal_contrast": False},
    "no-visual-reconstruction": {"rgb_reconstruction": False},
    "no-depth-prediction": {"depth_prediction": False},
    "stage1-only": {"stage1_only": True},
}
#: Each ablation's name in the paper's tables.
ABLATION_LABELS = {"no-temporal-contrast": "w/o TempLoss", "no-visual-reconstruction": "w/o Vis",
                   "no-depth-prediction": "w/o Tac", "stage1-only": "Stage I only"}
#: The ablations that change Stage I (its loss, or what is deployed); the others change Stage II only.
STAGE1_ABLATIONS = ("no-temporal-contrast", "stage1-only")


def study_ablation(name: str) -> tuple[str, int | None, str]:
    """An encoder ablation as a study names it (``recipes.pipeline``'s ``encoder_ablations``): one of
    ``ABLATION_LABELS`` or ``window-<L>`` -> (this recipe's ``ablation``, its ``window_length``, the paper's label)."""
    if name in ABLATION_LABELS:
        return name, None, ABLATION_LABELS[name]
    length = name.removeprefix("window-")
    if name.startswith("window-") and length.isdigit() and int(length) >= 2:
        return "none", int(length), f"L = {length}"
    raise SystemExit(f"encoder ablation {name!r}: expected one of {sorted(ABLATION_LABELS)} or window-<L> (a window "
                     f"of L >= 2 slots, e.g. window-3: the paper compares 3, 4, 5, 6)")


#: The collapse diagnostics (``encoders.latent_diagnostics``) logged as scalars.
LATENT_SCALARS = ("mu_p_std", "mu_p_std_ratio", "mu_q_std", "kl_per_dim", "active_units", "active_units_prior")


@dataclass
class Args(TorchArgs):
    """One pretraining stage (the encoder's own settings live in its preset)."""

    stage: Literal[1, 2]
    """1: align the visual and tactile ViTs; 2: the conditional latent, from a Stage I checkpoint."""
    data: str
    """Dataset folder (recipes/collect.py)."""
    out: str
    """Run folder."""
    encoder: str | None = None
    """Stage I checkpoint or run folder that Stage II starts from (required for --stage 2). With --stage 1 and
    --ablation stage1-only: the Stage I deployed as the "Stage I only" ablation, saved again without training."""
    preset: str = "pretrain_cpu_quick"
    """Training preset (``recipes/configs/<name>.toml``) or path; the flags override it."""
    encoder_preset: str = "encoder_cpu_quick"
    """Encoder preset (``recipes/configs/<name>.toml``) or path; Stage II reads it from --encoder."""
    ablation: Literal[tuple(sorted(ABLATIONS))] = "none"
    """The paper's ablations of the objectives (its Tables 3-4; ``ABLATION_LABELS`` gives their names there)."""
    window_length: int | None = None
    """L, overriding the encoder preset's (the paper compares 3, 4, 5, 6)."""
    steps: int = 300
    """Optimiser steps."""
    batch_size: int = 32
    """Windows per step and process."""
    lr: float = 1e-3
    """Peak learning rate (AdamW)."""
    weight_decay: float = 0.05
    """AdamW weight decay."""
    warmup_steps: int = 20
    """Linear warm-up, then cosine decay to a tenth of the peak."""
    grad_clip: float = 1.0
    """Gradient-norm clip."""
    ckpt_every: int = 50
    """Checkpoint period in steps: a kill loses at most this many."""
    log_every: int = 10
    """Logging period in steps."""
    eval_batches: int = 4
    """Held-out window batches for the diagnostics."""
    prior_fit_fraction: float = 0.25
    """Stage II only: the last this share of the steps trains only the conditional prior, on the KL term
    (``encoders.prior_fit_loss``); the others train every Stage II part on L_Stage2. Departure (the paper
    trains all jointly; see prior_fit_loss for the measurement): jointly trained, the prior lagged the
    posterior and deployed a near-constant mu_p. 0 trains jointly throughout."""
    whitening_batches: int = 16
    """Stage II only: pretraining window batches the token whitening is fitted on (``token_whitening`` of the
    encoder config; drawn with the seed, the same on every rank) before the first step."""
    seed: int = 0
    """Seed of the initial weights (the same on every rank), the sampler and the masks."""


@locks_out
def main(args: Args) -> Path:
    # ---------------------------------------------------------------- config
    world = init_world(torch_device(args))
    if not args.threads:
        torch.set_num_threads(max(1, torch.get_num_threads() // world.size))
    if args.whitening_batches < 1:
        raise SystemExit(f"whitening_batches must be >= 1, found {args.whitening_batches}: the token whitening is "
                         f"fitted on that many batches (set the encoder's token_whitening to 0 for none)")
    if not 0.0 <= args.prior_fit_fraction < 1.0:
        raise SystemExit(f"prior_fit_fraction must be in [0, 1), found {args.prior_fit_fraction}: it is the share "
                         "of the Stage II steps that fit only the prior after the joint ones")
    out = Path(args.out)
    ckpt_dir = out / "checkpoint"
    if args.stage == 2 and args.encoder is None and not ckpt_dir.exists():
        raise SystemExit("--stage 2 needs --encoder, a Stage I checkpoint or run folder: pass the Stage I run")
    overrides = dict(ABLATIONS[args.ablation])
    if args.window_length is not None:
        overrides["window_length"] = args.window_length
    init = str(find_checkpoint(args.encoder, STAGE_KINDS[1]).resolve()) if args.encoder else None
    if args.stage == 1 and init is not None:
        if args.ablation != "stage1-only":
            raise SystemExit(f"--stage 1 --encoder {args.encoder}: Stage I trains from scratch; an existing Stage I is "
                             f"only deployed as the 'Stage I only' ablation (--ablation stage1-only). Leave --encoder "
                             f"out, or pass --ablation stage1-only")
        return _deploy_stage1_only(init, args)
    if args.stage == 2:
        init_cfg = read_model(init, stage=1)[0] if init else read_model(ckpt_dir, stage=2)[0]  # or resuming
        cfg = VTMuseConfig.from_dict({**init_cfg.to_dict(), **overrides})
    else:
        cfg = load_preset(VTMuseConfig, args.encoder_preset, **overrides)

    # ---------------------------------------------------------------- data
    ds = open_dataset(args.data, verify="full")  # every file's sha256: about 1 s per 400 MB, against minutes of training
    if args.stage == 1 and len(ds.tasks) > cfg.num_tasks:  # one task token per task of the data (Stage II keeps I's)
        cfg = VTMuseConfig.from_dict({**cfg.to_dict(), "num_tasks": len(ds.tasks)})
    _check_fits(cfg, ds)
    rows = ds.rows(split="pretrain")
    if rows.numel() == 0:
        raise SystemExit(f"{args.data} has no pretraining episodes (all are in the bc/heldout splits)")
    loader = WindowLoader(ds, rows, cfg.window_length, cfg.stride, args.batch_size, seed=args.seed * 1000 + world.rank)
    # Derived values, computed once and logged.
    derived = {"rows": int(rows.numel()), "episodes": len(ds.episodes(split="pretrain")), "world_size": world.size,
               "windows_per_step": args.batch_size * world.size, "threads": torch.get_num_threads()}

    # ---------------------------------------------------------------- model (or resume)
    torch.manual_seed(args.seed)  # the same initial weights on every rank and every rerun
    masks_gen = torch.Generator().manual_seed(args.seed * 1000 + world.rank + 1)
    start = 0
    if ckpt_dir.exists():
        model, ckpt = load_model(ckpt_dir, cfg)
        if ckpt.kind != STAGE_KINDS[args.stage]:
            raise SystemExit(f"{ckpt_dir} holds a {ckpt.kind} checkpoint; this run is Stage {args.stage}: use "
                             f"another --out")
        state = ckpt.trainer
        start = int(state["step"])
        loader.sampler.load_state_dict({"generator": torch.tensor(state["sampler"][world.rank], dtype=torch.uint8)})
        masks_gen.set_state(torch.tensor(state["masks"][world.rank], dtype=torch.uint8))
        torch.set_rng_state(torch.tensor(state["torch_rng"][world.rank], dtype=torch.uint8))  # dropout
    else:
        model = build_stage1(cfg) if args.stage == 1 else stage2_from_stage1(init, cfg)
    model = model.to(world.device).train()
    if args.stage == 2 and not start and cfg.token_whitening > 0:  # a resumed run has it in its checkpoint
        draw = WindowLoader(ds, rows, cfg.window_length, cfg.stride, args.batch_size, seed=args.seed * 1000 + 999)
        spectrum = fit_token_whitening(model, [next(draw).to(world.device) for _ in range(args.whitening_batches)])
        derived["token_directions_above_1pct"] = {k: f"{v['alive']} of {v['dim']}" for k, v in spectrum.items()}
    compile_modules(args.compile, model)  # in place, before DDP wraps it: the checkpoint's keys are unchanged
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=args.lr, weight_decay=args.weight_decay)
    if start:
        load_optimizer(ckpt, optimizer)
    net = torch.nn.parallel.DistributedDataParallel(model) if world.size > 1 else model
    loss_fn = stage1_loss if args.stage == 1 else stage2_loss
    loss_kwargs = {"gather": world.size > 1} if args.stage == 1 else {}

    logger = make_logger(args.logger, out / "logs", f"stage{args.stage}") if world.is_main else None
    if world.is_main:
        RunInfo(stage=f"stage{args.stage}", seed=args.seed, data=str(Path(args.data).resolve()), encoder=init,
                settings={"train": asdict(args), "vt_muse": cfg.to_dict()},
                env={"image_size": cfg.image_size, "tactile_shape": list(cfg.tactile_size)}, derived=derived,
                resumed_at=start).write(out)
        print(f"stage {args.stage}: {derived}; starting at step {start} of {args.steps}")

    # ---------------------------------------------------------------- loop
    def checkpoint(step: int) -> None:
        # Every random stream of every rank, so that a resumed run continues exactly.
        states = {name: _gather_states(state, world) for name, state in (
            ("sampler", loader.sampler.generator.get_state()), ("masks", masks_gen.get_state()),
            ("torch_rng", torch.get_rng_state()))}
        if world.is_main:
            save_model(ckpt_dir, model, cfg, args.stage, tasks=ds.tasks, optimizer=optimizer,
                       trainer={"step": step, **states})

    # Stage II collapse diagnostics: held-out windows (the pretraining ones if the dataset holds none).
    held = ds.rows(split="heldout")
    diag_split = "heldout" if held.numel() else "pretrain"
    diag_rows = held if held.numel() else rows

    def diagnostic_batches(n: int) -> list:
        eval_loader = WindowLoader(ds, diag_rows, cfg.window_length, cfg.stride, args.batch_size, seed=12345)
        return [next(eval_loader).to(world.device) for _ in range(n)]

    watch = diagnostic_batches(1) if args.stage == 2 and world.is_main else None  # fixed, read every log step
    prior_fit_start = args.steps - round(args.prior_fit_fraction * args.steps) if args.stage == 2 else args.steps
    prior_params = list(model.encoder.prior.parameters()) if args.stage == 2 else []

    bar = tqdm(range(start, args.steps), initial=start, total=args.steps, disable=not world.is_main, desc=f"stage {args.stage}")
    wait_time = compute_time = 0.0
    for step in bar:
        t0 = time.perf_counter()
        batch = next(loader).to(world.device)
        t1 = time.perf_counter()
        for group in optimizer.param_groups:
            group["lr"] = args.lr * warmup_cosine(step, args.steps, args.warmup_steps)
        fit_prior = step >= prior_fit_start
        if fit_prior and step == prior_fit_start and world.is_main:
            bar.write(f"stage 2: steps {prior_fit_start + 1}-{args.steps} fit only the conditional prior (prior_fit_fraction)")
        with autocast(world.device, args.amp):
            if fit_prior:  # the unwrapped model: DDP would wait for gradients of the frozen parts
                loss, logs = prior_fit_loss(model, batch)
            else:
                loss, logs = loss_fn(net, batch, generator=masks_gen, **loss_kwargs)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if fit_prior and world.size > 1:
            for p in prior_params:  # what DDP does for the joint steps: the mean over ranks
                torch.distributed.all_reduce(p.grad)
                p.grad /= world.size
        grad_norm = torch.nn.utils.clip_grad_norm_(params, args.grad_clip)
        optimizer.step()
        wait_time, compute_time = wait_time + t1 - t0, compute_time + time.perf_counter() - t1
        if world.is_main and (step + 1) % args.log_every == 0:
            for key, value in logs.items():
                logger.log_scalar(f"train/{key}", value, step=step + 1)
            logger.log_scalar("train/grad_norm", float(grad_norm), step=step + 1)
            logger.log_scalar("train/lr", optimizer.param_groups[0]["lr"], step=step + 1)
            logger.log_scalar("perf/data_wait_fraction", wait_time / (wait_time + compute_time), step=step + 1)
            logger.log_scalar("perf/windows_per_second", args.log_every * derived["windows_per_step"] / (wait_time + compute_time), step=step + 1)
            postfix = {"loss": f"{logs['loss']:.3f}"}
            if watch is not None:
                latent = latent_diagnostics(model, watch)
                for key in LATENT_SCALARS:
                    logger.log_scalar(f"{diag_split}/{key}", latent[key], step=step + 1)
                postfix.update(kl=f"{logs['kl']:.1f}", mu_p_std=f"{latent['mu_p_std_ratio']:.3f}|mu_p|",
                               kl_dim=f"{latent['kl_per_dim']:.3f}", au=latent["active_units"])
            bar.set_postfix(postfix)
            wait_time = compute_time = 0.0
        if (step + 1) % args.ckpt_every == 0 or step + 1 == args.steps:
            checkpoint(step + 1)

    del net  # the DDP wrapper holds the process group: release it while every rank is alive

    # ---------------------------------------------------------------- diagnostics
    if world.is_main and args.stage == 2:
        report = {"split": "heldout", "windows": 0}
        batches = diagnostic_batches(args.eval_batches)
        if held.numel():
            report.update(reconstruction_metrics(model, batches), windows=args.eval_batches * args.batch_size)
            encoder = load_encoder(ckpt_dir)
            with torch.no_grad():
                feats = torch.cat([encoder.encode(b) for b in batches])
            latent_projection(feats, torch.cat([b["task_id"] for b in batches]), ds.tasks, out / "latents_pca.png")
        report["latent"] = {"split": diag_split, **latent_diagnostics(model, batches)}
        write_atomic(out / "diagnostics.json", json.dumps(report, indent=1))
        for key, value in report.items():
            if isinstance(value, float):
                logger.log_scalar(f"eval/{key}", value, step=args.steps)
        for key in LATENT_SCALARS:
            logger.log_scalar(f"eval/{key}", report["latent"][key], step=args.steps)
        summary = {k: v for k, v in report.items() if k != "latent"}
        print(f"diagnostics: {summary}")
        print("latent ({split} windows): ".format(**report["latent"])
              + ", ".join(f"{k} {report['latent'][k]:.4g}" for k in LATENT_SCALARS)
              + f" of {cfg.latent_dim} dimensions")
    if world.is_main:
        logger.close()
        print(f"checkpoint: {ckpt_dir}")
    close_world(world)
    return ckpt_dir


def _deploy_stage1_only(init: str, args: Args) -> Path:
    """The "Stage I only" ablation of an existing Stage I: its weights saved again with ``stage1_only=true``
    (the deployable feature mean_i s_i). No Stage I loss reads the flag, so training Stage I again for the
    ablation gives the same weights bit for bit; this skips that. -> the new checkpoint folder."""
    cfg, ckpt = read_model(init, stage=1)
    cfg = VTMuseConfig.from_dict({**cfg.to_dict(), **ABLATIONS["stage1-only"]})
    model = load_weights(Stage1Model(cfg), ckpt.tensors, f"Stage I checkpoint {ckpt.path}")
    out = Path(args.out)
    save_model(out / "checkpoint", model, cfg, 1, tasks=ckpt.config["tasks"])
    RunInfo(stage="stage1", seed=args.seed, data=str(Path(args.data).resolve()), encoder=init,
            settings={"train": asdict(args), "vt_muse": cfg.to_dict()},
            env={"image_size": cfg.image_size, "tactile_shape": list(cfg.tactile_size)},
            derived={"deployed_without_training": True}).write(out)
    print(f"stage 1: the 'Stage I only' ablation of {init}, deployed without training: {out / 'checkpoint'}")
    return out / "checkpoint"


def _check_fits(cfg, ds) -> None:
    """The dataset's images must have the sizes the encoder was configured for."""
    ds.require(("rgb", "tactile_left"), "pretraining")
    rgb, tac = ds.features["rgb"]["shape"], ds.features["tactile_left"]["shape"]
    if rgb[:2] != [cfg.image_size] * 2 or tac[:2] != list(cfg.tactile_size):
        raise SystemExit(f"the dataset holds rgb {rgb[:2]} and tactile {tac[:2]} images; the encoder config expects "
                         f"{[cfg.image_size] * 2} and {list(cfg.tactile_size)}: collect with matching sizes or change the preset")
    if len(ds.tasks) > cfg.num_tasks:
        raise SystemExit(f"the dataset has {len(ds.tasks)} tasks, the encoder config num_tasks={cfg.num_tasks}")


def _gather_states(state: torch.Tensor, world) -> list[list[int]]:
    """Every rank's generator state (for an exact resume of each rank's sampling)."""
    if world.size == 1:
        return [state.tolist()]
    states = [torch.empty_like(state) for _ in range(world.size)]
    torch.distributed.all_gather(states, state)
    return [s.tolist() for s in states]


if __name__ == "__main__":
    main(parse_args(Args, description=__doc__))
