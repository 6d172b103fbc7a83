"""Window tokens: modality, temporal-slot, relative-time and history embeddings, masked visual slots,
and the task context r_c (a learnable task token querying the window's tokens by cross-attention).

Paper (commented equations): e_i^time = e_i^slot + e^dt_{Delta_i}, Delta_i the distance of slot i to the
current step; v~_i = v_i + e^v + e_i^time + e^hist, h~_i likewise with e^h; a masked slot is
e^mask + e_i^time + e^masked; r_c = Attn(e_c, [V; H], [V; H]).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from encoders.config import VTMuseConfig
from encoders.frames import TactileEncoder, VisualEncoder
from encoders.transformer import CrossAttention


def sinusoid(positions: torch.Tensor, dim: int) -> torch.Tensor:
    """(N,) float -> (N, dim) sine/cosine features (Transformer position encoding)."""
    freqs = torch.exp(-math.log(10000.0) * torch.arange(0, dim, 2, dtype=torch.float32) / dim)  # (dim/2,)
    angles = positions[:, None].float() * freqs[None]  # (N, dim/2)
    return torch.cat([angles.sin(), angles.cos()], dim=-1)  # (N, dim)


class TokenEmbedding(nn.Module):
    """Adds the paper's embeddings to per-frame tokens (B, L, D) and builds masked visual slots."""

    def __init__(self, cfg: VTMuseConfig):
        super().__init__()
        L, D = cfg.window_length, cfg.token_dim
        self.num_visible = cfg.num_visible
        self.visual_modality = nn.Parameter(torch.randn(D) * 0.02)  # e^v
        self.tactile_modality = nn.Parameter(torch.randn(D) * 0.02)  # e^h
        self.history = nn.Parameter(torch.randn(D) * 0.02)  # e^hist
        self.slot = nn.Parameter(torch.randn(L, D) * 0.02)  # e_i^slot
        self.relative_time = nn.Linear(D, D)  # e^dt, a learnable map of sinusoid(Delta_i)
        nn.init.trunc_normal_(self.relative_time.weight, std=0.02)
        nn.init.zeros_(self.relative_time.bias)
        delta = (L - 1 - torch.arange(L)) * cfg.stride  # (L,) control steps back from the current one
        self.register_buffer("delta_features", sinusoid(delta, D), persistent=False)  # (L, D)

    def time(self) -> torch.Tensor:
        return self.slot + self.relative_time(self.delta_features)  # (L, D)

    def visual(self, v: torch.Tensor) -> torch.Tensor:
        """(B, n, D) tokens of slots 0..n-1 -> v~."""
        return v + self.visual_modality + self.time()[: v.shape[1]] + self.history  # (B, n, D)

    def tactile(self, h: torch.Tensor) -> torch.Tensor:
        """(B, L, D) -> h~."""
        return h + self.tactile_modality + self.time()[: h.shape[1]] + self.history  # (B, L, D)

    def masked_visual(self, mask_token: torch.Tensor, batch_size: int) -> torch.Tensor:
        """The K masked slots L-K..L-1: ``mask_token`` (e^mask + e^masked, Stage II's) + e_i^time, (B, K, D)."""
        tail = mask_token + self.time()[self.num_visible:]  # (K, D)
        return tail.expand(batch_size, -1, -1)  # (B, K, D)


class TaskContext(nn.Module):
    """r_c = Attn(e_c, tokens, tokens): (B,) task ids and (B, N, D) tokens -> (B, 1, D)."""

    def __init__(self, cfg: VTMuseConfig):
        super().__init__()
        self.num_tasks = cfg.num_tasks
        self.task_token = nn.Embedding(cfg.num_tasks, cfg.token_dim)  # e_c
        nn.init.normal_(self.task_token.weight, std=0.02)
        self.attn = CrossAttention(cfg.token_dim, cfg.num_heads)

    def forward(self, task_id: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        if task_id.dtype != torch.int64 or task_id.shape != tokens.shape[:1]:
            raise ValueError(f"task_id: expected ({tokens.shape[0]},) int64, found {tuple(task_id.shape)} "
                             f"{task_id.dtype}")
        if task_id.numel() and (int(task_id.min()) < 0 or int(task_id.max()) >= self.num_tasks):
            raise ValueError(f"task_id must be in [0, num_tasks={self.num_tasks}), found values in "
                             f"[{int(task_id.min())}, {int(task_id.max())}]; set num_tasks to the dataset's task count")
        return self.attn(self.task_token(task_id)[:, None], tokens)  # (B, 1, D)


class FrameTokens(nn.Module):
    """What both stages share, under the names their checkpoints use (Stage II starts from Stage I's): the frame
    encoders ``visual`` and ``tactile`` and the token embeddings ``embed``."""

    def __init__(self, cfg: VTMuseConfig):
        super().__init__()
        self.cfg = cfg
        self.visual = VisualEncoder(cfg)
        self.tactile = TactileEncoder(cfg)
        self.embed = TokenEmbedding(cfg)

    @torch.no_grad()
    def encode_frames(self, rgb: torch.Tensor, tactile_left: torch.Tensor, tactile_right: torch.Tensor):
        """Single frames (B, H, W, 3), (B, h, w, 3) x 2, uint8 -> visual and tactile tokens, each (B, D), before the
        embeddings (a per-frame cache stores these)."""
        return self.visual(rgb), self.tactile(tactile_left, tactile_right)
