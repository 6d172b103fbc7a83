"""A plain-PyTorch Vision Transformer, and its initialisation from a local pretrained checkpoint.

Pretrained weights: a safetensors file in the layout of timm's ``VisionTransformer`` (ViT, DeiT).
Our parameter names are timm's, so the key mapping is the identity on the keys we keep:

    timm / DeiT key                      -> ViT parameter        shape
    cls_token                            -> cls_token            (1, 1, D)
    pos_embed                            -> pos_embed            (1, 1 + N, D), grid resized bicubically
    patch_embed.proj.{weight,bias}       -> same                 (D, 3, p, p), (D,)
    blocks.{i}.norm1.{weight,bias}       -> same                 (D,)
    blocks.{i}.attn.qkv.{weight,bias}    -> same                 (3D, D), (3D,)
    blocks.{i}.attn.proj.{weight,bias}   -> same                 (D, D), (D,)
    blocks.{i}.norm2.{weight,bias}       -> same                 (D,)
    blocks.{i}.mlp.fc1.{weight,bias}     -> same                 (hidden, D), (hidden,)
    blocks.{i}.mlp.fc2.{weight,bias}     -> same                 (D, hidden), (D,)
    norm.{weight,bias}                   -> same                 (D,)
    head.*, head_dist.*, fc_norm.*       -> dropped (classifier heads)

A leading ``module.`` or ``model.`` prefix is stripped. Distilled DeiT (``dist_token``) and checkpoints
with registers are refused: their token layout differs.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from safetensors.torch import load_file
from torch import nn

from encoders.checkpoint import check_weights_fit
from encoders.transformer import LAYER_NORM_EPS, Block, init_weights

_DROPPED_PREFIXES = ("head.", "head_dist.", "fc_norm.")


class PatchEmbed(nn.Module):
    def __init__(self, patch_size: int, dim: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)  # (B, N, D)


class ViT(nn.Module):
    """(B, 3, S, S) normalised images -> (B, D) per-frame tokens (class token or patch mean)."""

    def __init__(self, image_size: int, patch_size: int, dim: int, depth: int, heads: int, mlp_ratio: float,
                 pool: str):
        super().__init__()
        if depth < 1:
            raise ValueError(f"ViT depth: expected at least 1 block, found {depth}; set vit_depth >= 1")
        self.grid = image_size // patch_size
        self.pool = pool
        self.patch_embed = PatchEmbed(patch_size, dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + self.grid**2, dim))
        self.blocks = nn.ModuleList(Block(dim, heads, mlp_ratio) for _ in range(depth))
        self.norm = nn.LayerNorm(dim, eps=LAYER_NORM_EPS)
        self.apply(init_weights)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.normal_(self.cls_token, std=1e-6)

    def forward(self, x: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        """``keep`` (B, n_keep) int64: indices of the patches each image keeps (random visual masking);
        the others are dropped before the first block. None keeps all."""
        tokens = self.patch_embed(x) + self.pos_embed[:, 1:]  # (B, N, D)
        if keep is not None:
            tokens = torch.gather(tokens, 1, keep[..., None].expand(-1, -1, tokens.shape[-1]))  # (B, n_keep, D)
        cls = (self.cls_token + self.pos_embed[:, :1]).expand(tokens.shape[0], -1, -1)  # (B, 1, D)
        tokens = torch.cat([cls, tokens], dim=1)  # (B, 1 + n, D)
        for block in self.blocks[:-1]:
            tokens = block(tokens)
        if self.pool == "cls":  # the last block's outputs of the patches are never read: the class token's alone
            return self.norm(self.blocks[-1](tokens, queries=1))[:, 0]  # (B, D)
        return self.norm(self.blocks[-1](tokens))[:, 1:].mean(dim=1)  # (B, D)

    def train_last_blocks(self, n: int) -> None:
        """Freezes the patch embedding, the class token, the position embedding and all but the last
        ``n`` blocks; the last ``n`` blocks and the final norm train (the paper's rule, n = 3)."""
        for p in self.parameters():
            p.requires_grad_(False)
        for module in [*self.blocks[len(self.blocks) - n:], self.norm]:
            for p in module.parameters():
                p.requires_grad_(True)

    def load_pretrained(self, path: str | Path) -> None:
        """Initialises every parameter from a timm/DeiT-layout safetensors file (mapping in the module
        docstring). Raises with expected and found shapes when the architectures differ."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"pretrained ViT file {path} not found; set pretrained_visual/"
                                    f"pretrained_tactile to a local .safetensors file, or to None for random init")
        self.load_state_dict(map_timm_state_dict(load_file(str(path)), self, source=str(path)))


def map_timm_state_dict(state: dict[str, torch.Tensor], vit: ViT,
                        source: str = "checkpoint") -> dict[str, torch.Tensor]:
    """timm/DeiT ViT state dict -> ``vit``'s state dict: prefixes stripped, heads dropped, the position
    embedding resized to ``vit``'s patch grid."""
    state = {k.removeprefix("module.").removeprefix("model."): v for k, v in state.items()}
    for token in ("dist_token", "reg_token"):
        if token in state:
            raise ValueError(f"{source} has a {token!r}: a distilled or register ViT, whose token layout this "
                             f"ViT does not have; export a plain ViT/DeiT checkpoint (class token only)")
    state = {k: v for k, v in state.items() if not k.startswith(_DROPPED_PREFIXES)}
    if "pos_embed" in state:
        state["pos_embed"] = _resize_pos_embed(state["pos_embed"], vit.grid)
    expected = vit.state_dict()
    check_weights_fit(expected, state, source, f"the configured ViT (depth {len(vit.blocks)}, width "
                      f"{vit.norm.normalized_shape[0]}, patch {vit.patch_embed.proj.kernel_size[0]})",
                      "Set vit_dim, vit_depth, vit_heads, patch_size and mlp_ratio to the checkpoint's architecture")
    return {k: v.to(expected[k].dtype) for k, v in state.items()}


def _resize_pos_embed(pos_embed: torch.Tensor, grid: int) -> torch.Tensor:
    """(1, 1 + g*g, D) -> (1, 1 + grid*grid, D), bicubic on the patch grid; the class slot is kept."""
    cls, patches = pos_embed[:, :1], pos_embed[:, 1:]
    old = int(round(patches.shape[1] ** 0.5))
    if old * old != patches.shape[1]:
        raise ValueError(f"pos_embed has {patches.shape[1]} patch positions, expected a square grid")
    if old == grid:
        return pos_embed
    D = patches.shape[-1]
    patches = patches.reshape(1, old, old, D).permute(0, 3, 1, 2).float()  # (1, D, g, g)
    patches = F.interpolate(patches, size=(grid, grid), mode="bicubic", align_corners=False)  # (1, D, G, G)
    return torch.cat([cls, patches.permute(0, 2, 3, 1).reshape(1, grid * grid, D).to(cls.dtype)], dim=1)
