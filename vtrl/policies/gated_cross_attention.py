"""How the ACT backbone reads the frozen VT-MUSE memory (the paper's "Action Policy").

The feature ``vt_feature`` (mu_p, 512-d) goes through a two-layer adapter (LayerNorm -> Linear ->
GELU -> Linear) into ``n_memory_tokens`` memory tokens U; intermediate backbone layers then read
it through gated cross-attention X' = X + g * CrossAttn(X, U, U) with g = sigmoid(gamma).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class MemoryAdapter(nn.Module):
    """``vt_feature`` (B, F) -> memory tokens U (B, M, D): LayerNorm -> Linear -> GELU -> Linear."""

    def __init__(self, feature_dim: int, d_model: int, n_tokens: int):
        super().__init__()
        self.n_tokens = n_tokens
        self.d_model = d_model
        self.net = nn.Sequential(
            nn.LayerNorm(feature_dim),
            nn.Linear(feature_dim, d_model),
            nn.GELU(),
            nn.Linear(d_model, n_tokens * d_model),
        )

    def forward(self, feature: Tensor) -> Tensor:
        return self.net(feature).unflatten(-1, (self.n_tokens, self.d_model))  # (B, M, D)


class GatedCrossAttention(nn.Module):
    """X' = X + sigmoid(gamma) * CrossAttn(X + pos, U, U), one learnable scalar gamma per layer.

    The query carries the backbone's positional embedding, as every attention in ACT does (DETR
    style: positions added to queries and keys, never to values); the memory tokens need none,
    the adapter already makes each one different.
    """

    def __init__(self, d_model: int, n_heads: int, dropout: float, gate_init: float):
        super().__init__()
        self.attention = nn.MultiheadAttention(d_model, n_heads, dropout=dropout, batch_first=True)
        self.dropout = nn.Dropout(dropout)
        self.gamma = nn.Parameter(torch.tensor(float(gate_init)))

    @property
    def gate(self) -> Tensor:
        """g = sigmoid(gamma), the weight of the memory read-out."""
        return torch.sigmoid(self.gamma)

    def forward(self, x: Tensor, pos: Tensor, memory: Tensor) -> Tensor:
        # x: (B, S, D), pos: (1, S, D), memory: (B, M, D)
        read = self.attention(x + pos, memory, memory, need_weights=False)[0]  # (B, S, D)
        return x + self.gate * self.dropout(read)
