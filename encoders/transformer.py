"""Pre-norm Transformer blocks and cross-attention, with timm's parameter names.

The names (``norm1``, ``attn.qkv``, ``attn.proj``, ``norm2``, ``mlp.fc1``, ``mlp.fc2``) are those of
timm's ``VisionTransformer`` so that a pretrained ViT loads without renaming (see ``vit.py``); the
temporal memory and latent Transformers use the same blocks.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

LAYER_NORM_EPS = 1e-6  # timm's ViT value: pretrained weights were trained with it


def init_weights(module: nn.Module) -> None:
    """timm's ViT initialisation: truncated-normal (std 0.02) linear weights, zero biases, unit norms."""
    if isinstance(module, nn.Linear):
        nn.init.trunc_normal_(module.weight, std=0.02)
        if module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


class Attention(nn.Module):
    """Multi-head self-attention with one fused ``qkv`` projection."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, queries: int | None = None) -> torch.Tensor:
        """(B, N, D) -> (B, N, D); with ``queries`` = n only the first n tokens attend (over all N): (B, n, D)."""
        B, N, D = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4)  # (3, B, h, N, d)
        q = qkv[0] if queries is None else qkv[0][:, :, :queries]  # (B, h, n, d)
        out = F.scaled_dot_product_attention(q, qkv[1], qkv[2])  # (B, h, n, d)
        return self.proj(out.transpose(1, 2).reshape(B, q.shape[2], D))  # (B, n, D)


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    """x + Attn(LN(x)), then x + MLP(LN(x))."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.attn = Attention(dim, heads)
        self.norm2 = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))

    def forward(self, x: torch.Tensor, queries: int | None = None) -> torch.Tensor:
        """(B, N, D) -> (B, N, D); with ``queries`` = n, the outputs of the first n tokens only, (B, n, D): each
        token's output is the same either way (the others still serve as keys and values)."""
        x = (x if queries is None else x[:, :queries]) + self.attn(self.norm1(x), queries)
        return x + self.mlp(self.norm2(x))


class Transformer(nn.Module):
    """A stack of blocks and a final LayerNorm: (B, N, D) -> (B, N, D)."""

    def __init__(self, dim: int, depth: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.blocks = nn.ModuleList(Block(dim, heads, mlp_ratio) for _ in range(depth))
        self.norm = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.apply(init_weights)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for block in self.blocks:
            x = block(x)
        return self.norm(x)


class CrossAttention(nn.Module):
    """Attn(Q, M, M): multi-head attention of queries over a memory, no residual."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)
        self.apply(init_weights)

    def forward(self, query: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        B, Nq, D = query.shape
        d = D // self.heads
        q = self.q(query).reshape(B, Nq, self.heads, d).transpose(1, 2)  # (B, h, Nq, d)
        kv = self.kv(memory).reshape(B, memory.shape[1], 2, self.heads, d).permute(2, 0, 3, 1, 4)  # (2, B, h, Nm, d)
        out = F.scaled_dot_product_attention(q, kv[0], kv[1])  # (B, h, Nq, d)
        return self.proj(out.transpose(1, 2).reshape(B, Nq, D))  # (B, Nq, D)
