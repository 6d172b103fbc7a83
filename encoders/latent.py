"""The latent Transformer: groups of tokens (U_p = [Q, C, r_c], or U_q = [Q, C, r_c, Y]) -> N(mu, diag sigma^2).

A learnable summary token is prepended; each group gets a learnable segment embedding so the
Transformer can tell queries, context, task and targets apart; mu and log sigma^2 are read from the
summary token's output. The prior and the posterior each have one (same architecture, own weights).
"""

from __future__ import annotations

import torch
from torch import nn

from encoders.config import VTMuseConfig
from encoders.transformer import Transformer, init_weights

#: Initial log sigma^2 (sigma ~ 0.14). The paper gives no initialisation; at sigma = 1 the sampled z is
#: mostly noise at first, the decoders learn to ignore it and the posterior collapses onto the prior
#: (seen in the tiny overfit run of tests/encoders/test_overfit.py).
INITIAL_LOGVAR = -4.0


class LatentGaussian(nn.Module):
    def __init__(self, cfg: VTMuseConfig, num_groups: int):
        super().__init__()
        D = cfg.token_dim
        self.summary = nn.Parameter(torch.randn(1, 1, D) * 0.02)
        self.segment = nn.Parameter(torch.randn(num_groups, D) * 0.02)
        self.transformer = Transformer(D, cfg.latent_depth, cfg.num_heads, cfg.mlp_ratio)
        self.head = nn.Linear(D, 2 * cfg.latent_dim)
        init_weights(self.head)
        nn.init.constant_(self.head.bias[cfg.latent_dim:], INITIAL_LOGVAR)

    def forward(self, groups: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """groups: tensors (B, n_g, D), in the order of the segments -> mu, log sigma^2, each (B, latent_dim)."""
        if len(groups) != self.segment.shape[0]:
            raise ValueError(f"expected {self.segment.shape[0]} token groups, found {len(groups)}")
        tokens = [g + self.segment[i] for i, g in enumerate(groups)]
        x = torch.cat([self.summary.expand(groups[0].shape[0], -1, -1), *tokens], dim=1)  # (B, 1 + sum n_g, D)
        mu, logvar = self.head(self.transformer(x)[:, 0]).chunk(2, dim=-1)  # (B, Z) each
        return mu, logvar
