"""Per-frame encoders: uint8 camera or tactile images in, one D-dimensional token per frame out.

Each holds its own preprocessing (uint8 HWC -> float CHW, ImageNet normalisation, which pretrained ViTs
expect), a ViT and a linear projection from the ViT width to ``token_dim``. The visual and tactile
encoders are separate instances: no shared parameters.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from encoders.config import VTMuseConfig
from encoders.transformer import init_weights
from encoders.vit import ViT

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _check_images(name: str, images: torch.Tensor, size: tuple[int, int]) -> None:
    if images.dtype != torch.uint8 or images.ndim != 4 or tuple(images.shape[1:]) != (*size, 3):
        raise ValueError(f"{name}: expected a (N, {size[0]}, {size[1]}, 3) uint8 tensor, found "
                         f"{tuple(images.shape)} {images.dtype}; the config's image sizes must match the data")


def to_unit_chw(images: torch.Tensor) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, 3, H, W) float32 in [0, 1]."""
    return images.permute(0, 3, 1, 2).float() / 255.0


class FrameEncoder(nn.Module):
    """ViT + projection: (N, 3, S, S) images in [0, 1] -> (N, token_dim)."""

    def __init__(self, cfg: VTMuseConfig, image_size: int, pretrained: bool):
        super().__init__()
        self.vit = ViT(image_size, cfg.patch_size, cfg.vit_dim, cfg.vit_depth, cfg.vit_heads, cfg.mlp_ratio,
                       cfg.vit_pool)
        self.proj = nn.Linear(cfg.vit_dim, cfg.token_dim)
        init_weights(self.proj)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        if pretrained:
            self.vit.train_last_blocks(cfg.trainable_blocks)

    def encode_unit(self, images: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        return self.proj(self.vit((images - self.mean) / self.std, keep))  # (N, D)


class VisualEncoder(FrameEncoder):
    """``rgb`` (N, H, W, 3) uint8 -> (N, token_dim)."""

    def __init__(self, cfg: VTMuseConfig):
        super().__init__(cfg, cfg.image_size, pretrained=cfg.pretrained_visual is not None)
        self.size = (cfg.image_size, cfg.image_size)

    def forward(self, rgb: torch.Tensor, keep: torch.Tensor | None = None) -> torch.Tensor:
        _check_images("rgb", rgb, self.size)
        return self.encode_unit(to_unit_chw(rgb), keep)  # (N, D)


class TactileEncoder(FrameEncoder):
    """Left and right (N, h, w, 3) uint8 -> side by side (N, 3, h, 2w) -> resized (N, 3, S, S) -> (N, token_dim)."""

    def __init__(self, cfg: VTMuseConfig):
        super().__init__(cfg, cfg.tactile_image_size, pretrained=cfg.pretrained_tactile is not None)
        self.pad_size = cfg.tactile_size
        self.size = (cfg.tactile_image_size, cfg.tactile_image_size)

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
        _check_images("tactile_left", left, self.pad_size)
        _check_images("tactile_right", right, self.pad_size)
        pair = torch.cat([to_unit_chw(left), to_unit_chw(right)], dim=-1)  # (N, 3, h, 2w)
        pair = F.interpolate(pair, size=self.size, mode="bilinear", align_corners=False, antialias=True)  # (N, 3, S, S)
        return self.encode_unit(pair)  # (N, D)
