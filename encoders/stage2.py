"""Stage II, latent modelling: the deployable encoder (conditional prior) plus the privileged posterior
and the reconstruction heads, trained by

    L_Stage2 = lambda_I L_rgb + lambda_D L_depth + beta KL(q || p),

    L_rgb   = 1/|M| sum_{j in M} || I^_j - I_j ||^2          (pixels in [0, 1], summed over the frame)
    L_depth = 1/|M| sum_{j in M} || m_j (dD^_j - dD_j) ||^2  (mm, summed over both pads' pixels)

each also averaged over the batch; M the K masked slots; m_j = 1 where both D_{j-1} and D_j are in contact
(> 0), the change of an existing contact (``depth_change_in_contact``, a departure; m_j = 1 everywhere in
the paper). The frame encoders (ViTs and projections) are frozen from Stage I and stay in eval mode; everything else trains (and, in ``recipes/pretrain``'s last
``prior_fit_fraction`` of the steps, only the prior: :func:`prior_fit_loss`). The posterior sees
U_q = [Q, C, r_c, Y], Y = the true visual tokens (whitened like the prior's, with embeddings and r_c) of the masked slots; it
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
from encoders.losses import gaussian_kl, gaussian_kl_per_dim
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
        if not self.cfg.depth_prediction:
            return keys
        depth = ("tactile_depth_left", "tactile_depth_right") if self.cfg.depth_change_in_contact else ()
        return keys + depth + ("delta_depth_left", "delta_depth_right")

    def _latents(self, w: dict, prior_only: bool = False) -> dict:
        """A checked window -> the prior's and the posterior's Gaussians, each (B, Z). ``prior_only``:
        gradients reach only the prior's own layers (the rest is computed without them)."""
        cfg, enc = self.cfg, self.encoder
        B, L, n = w["rgb"].shape[0], cfg.window_length, cfg.num_visible
        with torch.no_grad():
            v = enc.visual(flat_frames(w["rgb"])).view(B, L, -1)  # (B, L, D), the tail only feeds Y
            h = enc.tactile(flat_frames(w["tactile_left"]), flat_frames(w["tactile_right"]))  # (B * L, D)
        h = h.view(B, L, -1)  # (B, L, D)
        with torch.set_grad_enabled(torch.is_grad_enabled() and not prior_only):
            q, c, r = enc.condition(v[:, :n], h, w["task_id"])  # (B, K, D), (B, K, D), (B, 1, D)
            y = enc.embed.visual(enc.whiten_visual(v))[:, n:] + r  # (B, K, D)
            mu_q, logvar_q = self.posterior([q, c, r, y])  # (B, Z) each
        mu_p, logvar_p = enc.prior([q, c, r])  # (B, Z) each
        return {"mu_p": mu_p, "logvar_p": logvar_p, "mu_q": mu_q, "logvar_q": logvar_q}

    def latents(self, batch, prior_only: bool = False) -> dict:
        """Window batch -> ``mu_p``, ``logvar_p``, ``mu_q``, ``logvar_q``, each (B, Z), without decoding.
        ``prior_only``: gradients reach only the conditional prior's own layers."""
        keys = ("rgb", "tactile_left", "tactile_right", "task_id")
        return self._latents(read_window(batch, self.cfg, keys), prior_only)

    def forward(self, batch, latent: str = "posterior", generator: torch.Generator | None = None) -> dict:
        """Window batch -> predictions and targets of the masked slots. ``latent``: "posterior" (training,
        z ~ q) or "prior" (diagnostics as deployed, z = mu_p)."""
        if latent not in ("posterior", "prior"):
            raise ValueError(f"latent must be 'posterior' or 'prior', got {latent!r}")
        cfg = self.cfg
        w = read_window(batch, cfg, self.batch_keys())
        B, K, n = w["rgb"].shape[0], cfg.num_masked, cfg.num_visible
        gaussians = self._latents(w)
        mu_p, mu_q, logvar_q = gaussians["mu_p"], gaussians["mu_q"], gaussians["logvar_q"]
        if latent == "posterior":
            eps = torch.randn(mu_q.shape, generator=generator).to(mu_q.device)  # (B, Z)
            z = mu_q + (0.5 * logvar_q).exp() * eps
        else:
            z = mu_p
        out = {**gaussians, "z": z}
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
            if cfg.depth_change_in_contact:
                d = torch.stack([w["tactile_depth_left"], w["tactile_depth_right"]], dim=2)  # (B, L, 2, h, w)
                out["depth_in_contact"] = ((d[:, n - 1:-1] > 0) & (d[:, n:] > 0)).float()  # (B, K, 2, h, w): m_j
        return out


def frame_squared_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """||pred_j - target_j||^2 per masked frame, averaged over frames and batch: (B, K, ...) -> ().

    Summed over the frame's pixels, as the paper's equations write L_rgb and L_depth; its prose and tables
    say "MSE". The per-pixel mean was measured against this (vtrl issue 11, LiftBottle, quick preset):
    with beta = 1e-3 it collapses the posterior onto the prior (KL 0.0 nats, no active unit, mu_q and
    mu_p vary by 0.006 and 0.005 x their magnitude), so the sum stays."""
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
        m = out.get("depth_in_contact", 1.0)  # m_j: the pixels in contact in both slots, or all of them
        depth = frame_squared_error(m * out["depth"], m * out["depth_target"])
        loss, logs["depth"] = loss + cfg.lambda_depth * depth, depth.item()
        logs["depth_pixel_mse"] = (out["depth"] - out["depth_target"]).pow(2).mean().item()
    logs["loss"] = loss.item()
    return loss, logs


def prior_fit_loss(model, batch, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
    """beta KL(q || p) on a window batch with gradients into the conditional prior's own layers only
    (the prior Transformer and its head): the posterior, memory, readout and embeddings are held fixed.

    Departure (the paper trains every Stage II part jointly to the end): ``recipes/pretrain`` ends
    Stage II with such steps (``prior_fit_fraction``). Measured on LiftBottle at the quick preset (vtrl
    issue 11, 200 Stage II steps): trained jointly, the prior lags the posterior and outputs nearly its
    mean, a fixed pattern (per-dimension std 0.010 x |mu_p| on held-out windows, no active unit, KL 375
    nats) while mu_q varies (0.40 x |mu_q|, 476 active units); the head's bias is not the pattern (mean
    |b| 0.008 against |W x| 0.70). The same 200 steps ending with 50 prior-only ones give 0.25 x |mu_p|,
    416 active units and KL 130 nats. Those steps change only what is deployed, mu_p; the decoders keep
    reading the posterior they were trained on.
    ``model``: a Stage2Model (not a DDP wrapper: average the prior's gradients across ranks yourself)."""
    cfg = model.cfg
    g = model.latents(batch, prior_only=True)
    kl = gaussian_kl(g["mu_q"], g["logvar_q"], g["mu_p"], g["logvar_p"]).mean()
    loss = cfg.beta * kl
    return loss, {"kl": kl.item(), "loss": loss.item()}


@torch.no_grad()
def fit_token_whitening(model: Stage2Model, batches: list) -> dict:
    """Fit the encoder's token whitening (``cfg.token_whitening`` = eps > 0) on the frame tokens of window
    batches: the visual tokens of every slot (the posterior reads the masked ones), the tactile tokens
    of every slot. Done once, before the first Stage II step; the frame encoders are frozen, so the
    tokens' statistics do not change after. -> {"visual": summary, "tactile": summary} (TokenWhitening.fit)."""
    cfg, enc = model.cfg, model.encoder
    if not cfg.token_whitening > 0:
        raise ValueError(f"token_whitening={cfg.token_whitening}: nothing to fit (0 keeps the paper's tokens)")
    was_training = model.training
    model.eval()
    windows = [read_window(b, cfg, ("rgb", "tactile_left", "tactile_right", "task_id")) for b in batches]
    visual = torch.cat([enc.visual(flat_frames(w["rgb"])) for w in windows])  # (N * L, D)
    tactile = torch.cat([enc.tactile(flat_frames(w["tactile_left"]), flat_frames(w["tactile_right"]))
                         for w in windows])  # (N * L, D)
    model.train(was_training)
    return {"visual": enc.whiten_visual.fit(visual, cfg.token_whitening),
            "tactile": enc.whiten_tactile.fit(tactile, cfg.token_whitening)}


#: Burda et al. (2016): a latent dimension is active when its posterior mean varies across the data,
#: Var_x(E_q[z | x]) > 0.01.
ACTIVE_UNIT_VARIANCE = 0.01


@torch.no_grad()
def latent_diagnostics(model: Stage2Model, batches: list) -> dict:
    """Collapse diagnostics of the prior and posterior on window batches (held-out ones in pretraining),
    in eval mode (no dropout; the model's mode is restored). Scalars:

    ``mu_p_std``            per-dimension std of mu_p across the windows, averaged over dimensions
    ``mu_p_std_ratio``      mu_p_std / mean |mu_p|: near 0 when mu_p is a fixed pattern plus a tiny signal
    ``mu_q_std``            the same std for the posterior mean
    ``kl_per_dim``          KL(q || p) per dimension, averaged over windows and dimensions (nats)
    ``active_units``        dimensions whose posterior mean's variance across windows exceeds 0.01 (Burda)
    ``active_units_prior``  the same count for mu_p, the deployed feature

    and ``kl_per_dim_values``, the per-dimension KL averaged over windows (a list of Z floats).
    """
    was_training = model.training
    model.eval()
    outs = [model.latents(batch) for batch in batches]
    model.train(was_training)
    g = {k: torch.cat([o[k] for o in outs]) for k in outs[0]}  # (N, Z) each
    if g["mu_p"].shape[0] < 2:
        raise ValueError(f"latent diagnostics need >= 2 windows to measure variation, found {g['mu_p'].shape[0]}")
    kl = gaussian_kl_per_dim(g["mu_q"], g["logvar_q"], g["mu_p"], g["logvar_p"]).mean(0)  # (Z,)
    mu_p_std = g["mu_p"].std(0, unbiased=False).mean()
    return {
        "mu_p_std": mu_p_std.item(),
        "mu_p_std_ratio": (mu_p_std / g["mu_p"].abs().mean().clamp_min(1e-12)).item(),
        "mu_q_std": g["mu_q"].std(0, unbiased=False).mean().item(),
        "kl_per_dim": kl.mean().item(),
        "active_units": int((g["mu_q"].var(0, unbiased=False) > ACTIVE_UNIT_VARIANCE).sum()),
        "active_units_prior": int((g["mu_p"].var(0, unbiased=False) > ACTIVE_UNIT_VARIANCE).sum()),
        "kl_per_dim_values": [round(v, 6) for v in kl.tolist()],
    }
