"""Stage II, latent modelling: the deployable encoder (conditional prior) plus the privileged posterior
and the reconstruction heads, trained by

    L_Stage2 = lambda_I L_rgb + lambda_D L_depth + beta KL(q || p),

    L_rgb   = 1/|M| sum_{j in M} || I^_j - I_j ||^2          (pixels in [0, 1], summed over the frame)
    L_depth = 1/|M| sum_{j in M} || dD^_j - dD_j ||^2        (mm, summed over both pads' pixels)

each also averaged over the batch; M the K masked slots. The frame encoders (ViTs and projections) are
frozen from Stage I and stay in eval mode; everything else trains. The posterior sees
U_q = [Q, C, r_c, Y], Y = the true visual tokens (with embeddings and r_c) of the masked slots; it
shares the memory and readout with the prior and has its own latent Transformer of the same shape.
In training z ~ q (reparameterised); the RGB and depth decoders read z + e_j^frame (one frame
embedding per masked slot, shared by both decoders).
"""

from __future__ import annotations

import torch
from torch import nn

from encoders.config import VTMuseConfig
from encoders.decoders import ConvDecoder
from encoders.encoder import VTMuseEncoder
from encoders.frames import to_unit_chw
from encoders.latent import LatentGaussian
from encoders.losses import gaussian_kl
from encoders.window import flat_frames, read_window


class Stage2Model(nn.Module):
    def __init__(self, cfg: VTMuseConfig):
        super().__init__()
        if cfg.stage1_only:
            raise ValueError("stage1_only=True: the 'Stage I only' ablation has no Stage II; deploy the Stage I "
                             "checkpoint with load_encoder, or set stage1_only=false")
        self.cfg = cfg
        self.encoder = VTMuseEncoder(cfg)
        for module in (self.encoder.visual, self.encoder.tactile):
            module.requires_grad_(False)
        self.posterior = LatentGaussian(cfg, num_groups=4)
        self.frame_embedding = nn.Parameter(torch.randn(cfg.num_masked, cfg.latent_dim) * 0.02)  # e_j^frame
        self.rgb_decoder = (ConvDecoder(cfg.latent_dim, 3, (cfg.image_size,) * 2, cfg.decoder_channels)
                            if cfg.rgb_reconstruction else None)
        self.depth_decoder = (ConvDecoder(cfg.latent_dim, 2, cfg.tactile_size, cfg.decoder_channels)
                              if cfg.depth_prediction else None)

    def train(self, mode: bool = True) -> Stage2Model:
        super().train(mode)
        self.encoder.visual.eval()
        self.encoder.tactile.eval()
        return self

    def batch_keys(self) -> tuple[str, ...]:
        keys = ("rgb", "tactile_left", "tactile_right", "task_id")
        return keys + (("delta_depth_left", "delta_depth_right") if self.cfg.depth_prediction else ())

    def forward(self, batch, latent: str = "posterior", generator: torch.Generator | None = None) -> dict:
        """Window batch -> predictions and targets of the masked slots. ``latent``: "posterior" (training,
        z ~ q) or "prior" (diagnostics as deployed, z = mu_p)."""
        if latent not in ("posterior", "prior"):
            raise ValueError(f"latent must be 'posterior' or 'prior', got {latent!r}")
        cfg, enc = self.cfg, self.encoder
        w = read_window(batch, cfg, self.batch_keys())
        B, L, K, n = w["rgb"].shape[0], cfg.window_length, cfg.num_masked, cfg.num_visible
        with torch.no_grad():
            v = enc.visual(flat_frames(w["rgb"])).view(B, L, -1)  # (B, L, D), the tail only feeds Y
            h = enc.tactile(flat_frames(w["tactile_left"]), flat_frames(w["tactile_right"]))  # (B * L, D)
        h = h.view(B, L, -1)  # (B, L, D)
        q, c, r = enc.condition(v[:, :n], h, w["task_id"])
        mu_p, logvar_p = enc.prior([q, c, r])  # (B, Z) each
        y = enc.embed.visual(v)[:, n:] + r  # (B, K, D)
        mu_q, logvar_q = self.posterior([q, c, r, y])  # (B, Z) each
        if latent == "posterior":
            eps = torch.randn(mu_q.shape, generator=generator).to(mu_q.device)  # (B, Z)
            z = mu_q + (0.5 * logvar_q).exp() * eps
        else:
            z = mu_p
        out = {"mu_p": mu_p, "logvar_p": logvar_p, "mu_q": mu_q, "logvar_q": logvar_q, "z": z}
        z_frames = (z[:, None] + self.frame_embedding).flatten(0, 1)  # (B * K, Z)
        if self.rgb_decoder is not None:
            S = cfg.image_size
            out["rgb"] = torch.sigmoid(self.rgb_decoder(z_frames)).view(B, K, 3, S, S)  # (B, K, 3, S, S)
            out["rgb_target"] = to_unit_chw(flat_frames(w["rgb"][:, n:])).view(B, K, 3, S, S)
        if self.depth_decoder is not None:
            out["depth"] = self.depth_decoder(z_frames).view(B, K, 2, *cfg.tactile_size)  # (B, K, 2, h, w)
            # delta_depth[:, i - 1] = D_i - D_{i-1}: the masked slots n..L-1 are entries n-1..L-2
            out["depth_target"] = torch.stack([w["delta_depth_left"][:, n - 1:], w["delta_depth_right"][:, n - 1:]],
                                              dim=2)  # (B, K, 2, h, w)
        return out


def frame_squared_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """||pred_j - target_j||^2 per masked frame, averaged over frames and batch: (B, K, ...) -> ()."""
    return (pred - target).pow(2).flatten(2).sum(dim=-1).mean()


def stage2_loss(model, batch, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
    """L_Stage2 on a window batch -> (loss, logs); logs also hold the per-pixel MSEs for reading.
    ``model``: a Stage2Model, or one wrapped in DistributedDataParallel (every term is per sample)."""
    cfg = getattr(model, "module", model).cfg
    out = model(batch, latent="posterior", generator=generator)
    kl = gaussian_kl(out["mu_q"], out["logvar_q"], out["mu_p"], out["logvar_p"]).mean()
    loss, logs = cfg.beta * kl, {"kl": kl.item()}
    if "rgb" in out:
        rgb = frame_squared_error(out["rgb"], out["rgb_target"])
        loss, logs["rgb"] = loss + cfg.lambda_rgb * rgb, rgb.item()
        logs["rgb_pixel_mse"] = (out["rgb"] - out["rgb_target"]).pow(2).mean().item()
    if "depth" in out:
        depth = frame_squared_error(out["depth"], out["depth_target"])
        loss, logs["depth"] = loss + cfg.lambda_depth * depth, depth.item()
        logs["depth_pixel_mse"] = (out["depth"] - out["depth_target"]).pow(2).mean().item()
    logs["loss"] = loss.item()
    return loss, logs
