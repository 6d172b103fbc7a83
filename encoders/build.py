"""Building the models: Stage I from a config (with optional pretrained ViTs), Stage II from a Stage I
checkpoint, any stage from its own checkpoint (to resume), and the deployable encoder; saving them.

A stage's checkpoint (``encoders.checkpoint``) is of kind ``STAGE_KINDS[stage]`` with the config
``{"vt_muse": VTMuseConfig.to_dict(), "tasks": [...]}``: ``tasks`` is the task list ``task_id`` indexes
(pretraining stores its dataset's; None if unknown).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from encoders.checkpoint import Checkpoint, check_same_config, load_weights, read_checkpoint, write_checkpoint
from encoders.config import VTMuseConfig
from encoders.encoder import VTMuseEncoder
from encoders.stage1 import Stage1Model
from encoders.stage2 import Stage2Model

#: Checkpoint kinds of the two stages' models.
STAGE_KINDS = {1: "vt-muse-stage1", 2: "vt-muse-stage2"}
#: What ``load_encoder`` deploys: a Stage II checkpoint, or a Stage I one of the "Stage I only" ablation.
ENCODER_KINDS = tuple(STAGE_KINDS.values())

#: Fields that shape the Stage I weights (frame encoders and token embeddings): Stage II must keep them.
FRAME_FIELDS = ("window_length", "stride", "image_size", "tactile_size", "tactile_image_size", "patch_size",
                "vit_dim", "vit_depth", "vit_heads", "mlp_ratio", "vit_pool", "token_dim")


def save_model(path: str | Path, model: nn.Module, cfg: VTMuseConfig, stage: int, tasks: list[str] | None = None,
               optimizer: torch.optim.Optimizer | None = None, trainer: dict | None = None) -> Path:
    """Publish the Stage ``stage`` ``model`` (built from ``cfg``) as a checkpoint folder at ``path``, with the
    task list ``tasks`` and, to resume its training, the ``optimizer`` and ``trainer`` state."""
    if stage not in STAGE_KINDS:
        raise ValueError(f"stage must be 1 or 2, got {stage}")
    return write_checkpoint(path, STAGE_KINDS[stage], {"vt_muse": cfg.to_dict(), "tasks": tasks}, model.state_dict(),
                            optimizer=optimizer, trainer=trainer)


def read_model(path: str | Path, stage: int | None = None) -> tuple[VTMuseConfig, Checkpoint]:
    """(config, checkpoint) of the Stage I or II checkpoint at ``path`` (of Stage ``stage`` only, if given)."""
    ckpt = read_checkpoint(path, ENCODER_KINDS if stage is None else STAGE_KINDS[stage])
    try:
        return VTMuseConfig.from_dict(ckpt.config["vt_muse"]), ckpt
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{ckpt.path}/config.json: the stored VT-MUSE config is invalid ({e}); use another "
                         f"checkpoint or retrain") from None


def build_stage1(cfg: VTMuseConfig) -> Stage1Model:
    """A fresh Stage I model; ViTs initialised from ``pretrained_visual``/``pretrained_tactile`` if set."""
    model = Stage1Model(cfg)
    if cfg.pretrained_visual is not None:
        model.visual.vit.load_pretrained(cfg.pretrained_visual)
    if cfg.pretrained_tactile is not None:
        model.tactile.vit.load_pretrained(cfg.pretrained_tactile)
    return model


def stage2_from_stage1(path: str | Path, cfg: VTMuseConfig | None = None) -> Stage2Model:
    """A Stage II model whose frame encoders and embeddings come from the Stage I checkpoint at ``path``.
    ``cfg``: the Stage II config (default: the checkpoint's); it must agree on :data:`FRAME_FIELDS`."""
    stored, ckpt = read_model(path, stage=1)
    cfg = cfg or stored
    check_same_config(cfg.to_dict(), stored.to_dict(), f"the frame encoders of Stage I checkpoint {ckpt.path} "
                      f"differ from this run's config (expected)", "Run with the checkpoint's settings for these "
                      f"fields", FRAME_FIELDS)
    model = Stage2Model(cfg)
    stage1 = load_weights(Stage1Model(cfg), ckpt.tensors, f"Stage I checkpoint {ckpt.path}")
    for name in ("visual", "tactile", "embed"):
        getattr(model.encoder, name).load_state_dict(getattr(stage1, name).state_dict())
    return model


def load_model(path: str | Path, cfg: VTMuseConfig | None = None) -> tuple[nn.Module, Checkpoint]:
    """(model, checkpoint) to resume training: the Stage I or II model of the checkpoint at ``path``, in
    train mode. ``cfg``: the run's config; refused if it differs from the checkpoint's."""
    stored, ckpt = read_model(path)
    if cfg is not None:
        check_same_config(cfg.to_dict(), stored.to_dict(), f"checkpoint {ckpt.path} holds another config than "
                          f"this run's (expected)", "Run with the checkpoint's settings, or start from a fresh --out")
    model = (Stage1Model if ckpt.kind == STAGE_KINDS[1] else Stage2Model)(stored)
    return load_weights(model, ckpt.tensors, f"checkpoint {ckpt.path}").train(), ckpt


def load_encoder(path: str | Path) -> VTMuseEncoder | Stage1Model:
    """The deployable encoder of a checkpoint, in eval mode with no trainable parameters: a Stage II
    checkpoint gives the conditional prior (``VTMuseEncoder``, feature mu_p); a Stage I checkpoint of the
    "Stage I only" ablation (``stage1_only=true``) gives the Stage I model (feature mean_i s_i)."""
    cfg, ckpt = read_model(path)
    if ckpt.kind == STAGE_KINDS[1]:
        if not cfg.stage1_only:
            raise ValueError(f"{ckpt.path} is a Stage I checkpoint: train Stage II from it (stage2_from_stage1) and "
                             f"deploy that, or train Stage I with stage1_only=true for the 'Stage I only' ablation")
        model = load_weights(Stage1Model(cfg), ckpt.tensors, f"checkpoint {ckpt.path}")
    else:
        prefix = "encoder."
        state = {k[len(prefix):]: v for k, v in ckpt.tensors.items() if k.startswith(prefix)}
        model = load_weights(VTMuseEncoder(cfg), state, f"checkpoint {ckpt.path} (its {prefix}* weights)")
    return model.eval().requires_grad_(False)
