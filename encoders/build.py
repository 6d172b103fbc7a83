"""Building the models: Stage I from a config (with optional pretrained ViTs), Stage II from a Stage I
checkpoint, any stage from its own checkpoint (to resume), and the deployable encoder."""

from __future__ import annotations

from pathlib import Path

from encoders.checkpoint import load_state, read_checkpoint
from encoders.config import VTMuseConfig
from encoders.encoder import VTMuseEncoder
from encoders.stage1 import Stage1Model
from encoders.stage2 import Stage2Model

#: Fields that shape the Stage I weights (frame encoders and token embeddings): Stage II must keep them.
FRAME_FIELDS = ("window_length", "stride", "image_size", "tactile_size", "tactile_image_size", "patch_size",
                "vit_dim", "vit_depth", "vit_heads", "mlp_ratio", "vit_pool", "token_dim")


def check_same_config(found: VTMuseConfig, expected: VTMuseConfig, source: str,
                      fields: tuple[str, ...] | None = None) -> None:
    """Raises naming every field (of ``fields``, default all) where the two configs differ."""
    found_d, expected_d = found.to_dict(), expected.to_dict()
    diff = [f"{k}: checkpoint {found_d[k]!r}, run {expected_d[k]!r}" for k in (fields or sorted(expected_d))
            if found_d[k] != expected_d[k]]
    if diff:
        raise ValueError(f"the config of {source} differs from the run's config: {'; '.join(diff)}. Run with "
                         f"the checkpoint's settings for these fields, or start from a fresh output folder")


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
    ckpt = read_checkpoint(path, stage=1)
    cfg = cfg or ckpt.config
    check_same_config(ckpt.config, cfg, f"Stage I checkpoint {path}", FRAME_FIELDS)
    model = Stage2Model(cfg)
    stage1 = Stage1Model(cfg)
    load_state(stage1, ckpt.state_dict, f"Stage I checkpoint {path}")
    for name in ("visual", "tactile", "embed"):
        getattr(model.encoder, name).load_state_dict(getattr(stage1, name).state_dict())
    return model


def load_model(path: str | Path, cfg: VTMuseConfig | None = None):
    """(model, checkpoint) to resume training: the Stage I or II model of the checkpoint at ``path``, in
    train mode. ``cfg``: the run's config; refused if it differs from the checkpoint's."""
    ckpt = read_checkpoint(path)
    if cfg is not None:
        check_same_config(ckpt.config, cfg, f"checkpoint {path}")
    model = (Stage1Model if ckpt.stage == 1 else Stage2Model)(ckpt.config)
    load_state(model, ckpt.state_dict, f"checkpoint {path}")
    return model.train(), ckpt


def load_encoder(path: str | Path) -> VTMuseEncoder | Stage1Model:
    """The deployable encoder of a checkpoint, in eval mode with no trainable parameters: a Stage II
    checkpoint gives the conditional prior (``VTMuseEncoder``, feature mu_p); a Stage I checkpoint of the
    "Stage I only" ablation (``stage1_only=true``) gives the Stage I model (feature mean_i s_i)."""
    ckpt = read_checkpoint(path)
    if ckpt.stage == 1:
        if not ckpt.config.stage1_only:
            raise ValueError(f"{path} is a Stage I checkpoint: train Stage II from it (stage2_from_stage1) and "
                             f"deploy that, or train Stage I with stage1_only=true for the 'Stage I only' ablation")
        model = Stage1Model(ckpt.config)
        load_state(model, ckpt.state_dict, f"checkpoint {path}")
    else:
        model = VTMuseEncoder(ckpt.config)
        prefix = "encoder."
        state = {k[len(prefix):]: v for k, v in ckpt.state_dict.items() if k.startswith(prefix)}
        load_state(model, state, f"checkpoint {path} (its {prefix}* weights)")
    return model.eval().requires_grad_(False)
