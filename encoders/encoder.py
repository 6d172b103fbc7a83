"""`VTMuseEncoder`: the deployable encoder (Stage II's conditional prior), window -> mu_p.

    v_1..v_{L-K}, h_1..h_L      per-frame tokens (frozen ViTs; the last K frames' RGB is never encoded),
                                read through a fixed whitening (``token_whitening``, a departure; unfitted: none)
    v_bar = [v~_1..v~_{L-K}, masked slots]        h~ = h + embeddings
    r_c = Attn(e_c, [v_bar; h~])                  task context, injected (+ r_c) into every token
    M = F_mem([v_bar_1, h~_1, ..., v_bar_L, h~_L])
    Q = h~_{L-K+1..L} + e^query + r_c,  C = Attn(Q, M, M)
    mu_p, log sigma_p^2 = prior([Q, C, r_c])

Two ways in, equal bit for bit: ``encode(window)``, or ``encode_frames`` once per frame (cacheable)
followed by ``encode_tokens``.
"""

from __future__ import annotations

import torch
from torch import nn

from encoders.config import VTMuseConfig
from encoders.latent import LatentGaussian
from encoders.tokens import FrameTokens, TaskContext
from encoders.transformer import CrossAttention, Transformer
from encoders.whitening import TokenWhitening
from encoders.window import read_window


def interleave(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, L, D), (B, L, D) -> (B, 2L, D) as [a_1, b_1, ..., a_L, b_L]."""
    return torch.stack([a, b], dim=2).flatten(1, 2)  # (B, 2L, D)


class VTMuseEncoder(FrameTokens):
    def __init__(self, cfg: VTMuseConfig):
        super().__init__(cfg)
        D = cfg.token_dim
        # e^mask + e^masked: the paper adds two learnable vectors to every masked slot; their sum is one.
        self.mask_token = nn.Parameter(torch.randn(D) * 0.02)
        self.task = TaskContext(cfg)
        self.memory = Transformer(D, cfg.memory_depth, cfg.num_heads, cfg.mlp_ratio)
        self.query_role = nn.Parameter(torch.randn(D) * 0.02)  # e^query
        self.readout = CrossAttention(D, cfg.num_heads)
        self.prior = LatentGaussian(cfg, num_groups=3)
        self.whiten_visual = TokenWhitening(D)  # fitted when Stage II starts (encoders.fit_token_whitening)
        self.whiten_tactile = TokenWhitening(D)

    @property
    def feature_dim(self) -> int:
        return self.cfg.latent_dim

    def condition(self, v_visible: torch.Tensor, h: torch.Tensor, task_id: torch.Tensor):
        """Per-frame tokens of the visible slots (B, L-K, D) and of all tactile slots (B, L, D) ->
        Q (B, K, D), C (B, K, D), r_c (B, 1, D)."""
        B, K = h.shape[0], self.cfg.num_masked
        v_visible, h = self.whiten_visual(v_visible), self.whiten_tactile(h)  # (B, L-K, D), (B, L, D)
        masked = self.embed.masked_visual(self.mask_token, B)  # (B, K, D)
        v_bar = torch.cat([self.embed.visual(v_visible), masked], dim=1)  # (B, L, D)
        h_tilde = self.embed.tactile(h)  # (B, L, D)
        r = self.task(task_id, torch.cat([v_bar, h_tilde], dim=1))  # (B, 1, D)
        memory = self.memory(interleave(v_bar + r, h_tilde + r))  # (B, 2L, D)
        q = h_tilde[:, -K:] + self.query_role + r  # (B, K, D)
        c = self.readout(q, memory)  # (B, K, D)
        return q, c, r

    @torch.no_grad()
    def encode_tokens(self, visual_tokens: torch.Tensor, tactile_tokens: torch.Tensor,
                      task_id: torch.Tensor) -> torch.Tensor:
        """Per-frame tokens (B, L, D), oldest slot first, and task ids (B,) -> mu_p (B, latent_dim).
        The visual tokens of the last K slots are ignored (masked)."""
        L, D = self.cfg.window_length, self.cfg.token_dim
        for name, x in (("visual_tokens", visual_tokens), ("tactile_tokens", tactile_tokens)):
            if x.ndim != 3 or tuple(x.shape[1:]) != (L, D):
                raise ValueError(f"{name}: expected (B, {L}, {D}), found {tuple(x.shape)}")
        q, c, r = self.condition(visual_tokens[:, : self.cfg.num_visible], tactile_tokens, task_id)
        return self.prior([q, c, r])[0]  # (B, Z)

    @torch.no_grad()
    def encode(self, window) -> torch.Tensor:
        """A window batch (dict or TensorDict: ``rgb``, ``tactile_left``, ``tactile_right``, ``task_id``)
        -> mu_p (B, latent_dim) float32. The RGB frames of the last K slots are not read."""
        w = read_window(window, self.cfg, ("rgb", "tactile_left", "tactile_right", "task_id"))
        # Slot by slot, B frames per call, as a per-frame cache calls encode_frames: CPU kernels round
        # differently for other batch sizes, and this keeps the two paths equal bit for bit.
        v = torch.stack([self.visual(w["rgb"][:, i]) for i in range(self.cfg.num_visible)], dim=1)  # (B, L-K, D)
        h = torch.stack([self.tactile(w["tactile_left"][:, i], w["tactile_right"][:, i])
                         for i in range(self.cfg.window_length)], dim=1)  # (B, L, D)
        q, c, r = self.condition(v, h, w["task_id"])
        return self.prior([q, c, r])[0]  # (B, Z)
