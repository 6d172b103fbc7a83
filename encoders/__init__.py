"""The VT-MUSE visuotactile encoder (torch and safetensors only: no torchrl, tensordict, envs or vtrl).

Training (what ``recipes/pretrain.py`` calls)::

    cfg = load_preset(VTMuseConfig, "encoder_cpu_quick")  # recipes/configs/encoder_cpu_quick.toml
    model = build_stage1(cfg)                               # Stage I
    loss, logs = stage1_loss(model, batch, gather=ddp)      # batch: dict or TensorDict of a window
    save_checkpoint(out, model, cfg, stage=1, optimizer=opt, extra={"step": step})
    model = stage2_from_stage1(out)                         # Stage II, frame encoders frozen
    loss, logs = stage2_loss(model, batch)
    model, ckpt = load_model(out, cfg); load_optimizer(out, opt)   # resume

Deployment::

    encoder = load_encoder(path)                            # eval, conditional prior only
    mu_p = encoder.encode(window)                           # (B, 512)
    v, h = encoder.encode_frames(rgb, tactile_left, tactile_right)   # per frame, cacheable
    mu_p = encoder.encode_tokens(V, H, task_id)             # (B, L, D) tokens -> (B, 512)
"""

from encoders.build import build_stage1, check_same_config, load_encoder, load_model, stage2_from_stage1
from encoders.checkpoint import Checkpoint, load_optimizer, load_state, read_checkpoint, save_checkpoint
from encoders.config import VTMuseConfig
from encoders.encoder import VTMuseEncoder
from encoders.metrics import mse, psnr, ssim
from encoders.optimizer_state import load_optimizer_state, save_optimizer_state
from encoders.presets import load_preset, preset_path
from encoders.stage1 import Stage1Model, random_patch_masks, stage1_loss
from encoders.stage2 import Stage2Model, latent_diagnostics, prior_fit_loss, stage2_loss

__all__ = [
    "Checkpoint", "Stage1Model", "Stage2Model", "VTMuseConfig", "VTMuseEncoder", "build_stage1",
    "check_same_config", "latent_diagnostics", "load_encoder", "load_model", "load_optimizer", "load_state", "mse",
    "load_optimizer_state", "load_preset", "preset_path", "prior_fit_loss", "psnr", "random_patch_masks", "read_checkpoint", "save_checkpoint",
    "save_optimizer_state", "ssim", "stage1_loss",
    "stage2_from_stage1", "stage2_loss",
]
