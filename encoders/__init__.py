"""The VT-MUSE visuotactile encoder (torch and safetensors only: no torchrl, tensordict, envs or vtrl).

Training (what ``recipes/pretrain.py`` calls)::

    cfg = load_preset(VTMuseConfig, "encoder_cpu_quick")  # recipes/configs/encoder_cpu_quick.toml
    model = build_stage1(cfg)                               # Stage I
    loss, logs = stage1_loss(model, batch, gather=ddp)      # batch: dict or TensorDict of a window
    save_model(out, model, cfg, stage=1, tasks=tasks, optimizer=opt, trainer={"step": step})
    model = stage2_from_stage1(out)                         # Stage II, frame encoders frozen
    loss, logs = stage2_loss(model, batch)
    model, ckpt = load_model(out, cfg); load_optimizer(ckpt, opt)   # resume; ckpt.trainer["step"]

Deployment::

    encoder = load_encoder(path)                            # eval, conditional prior only
    mu_p = encoder.encode(window)                           # (B, 512)
    v, h = encoder.encode_frames(rgb, tactile_left, tactile_right)   # per frame, cacheable
    mu_p = encoder.encode_tokens(V, H, task_id)             # (B, L, D) tokens -> (B, 512)

Every model of vtrl is saved as the checkpoint folder of ``encoders.checkpoint``, written through
``encoders.atomic``. Names are imported on first use (PEP 562), so that ``encoders.atomic``, which needs
only the standard library, loads without torch.
"""

from encoders.lazy import lazy_exports

__getattr__, __all__ = lazy_exports(__name__, {
    "write_atomic": "encoders.atomic", "publish_folder": "encoders.atomic",
    "ENCODER_KINDS": "encoders.build", "STAGE_KINDS": "encoders.build", "build_stage1": "encoders.build",
    "load_encoder": "encoders.build", "load_model": "encoders.build", "read_model": "encoders.build",
    "save_model": "encoders.build", "stage2_from_stage1": "encoders.build",
    "Checkpoint": "encoders.checkpoint", "check_same_config": "encoders.checkpoint",
    "check_weights_fit": "encoders.checkpoint", "find_checkpoint": "encoders.checkpoint",
    "load_optimizer": "encoders.checkpoint", "load_weights": "encoders.checkpoint",
    "read_checkpoint": "encoders.checkpoint", "write_checkpoint": "encoders.checkpoint",
    "VTMuseConfig": "encoders.config", "load_preset": "encoders.presets", "preset_path": "encoders.presets",
    "VTMuseEncoder": "encoders.encoder",
    "mse": "encoders.metrics", "psnr": "encoders.metrics", "ssim": "encoders.metrics",
    "Stage1Model": "encoders.stage1", "random_patch_masks": "encoders.stage1", "stage1_loss": "encoders.stage1",
    "Stage2Model": "encoders.stage2", "latent_diagnostics": "encoders.stage2", "prior_fit_loss": "encoders.stage2",
    "fit_token_whitening": "encoders.stage2",
    "stage2_loss": "encoders.stage2",
})
