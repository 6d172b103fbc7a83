"""The convolutional decoders of Stage II: z + e_j^frame -> a masked RGB frame, or the two pads' depth changes.

(N, Z) -> linear -> (C, H/8, W/8) -> 3 x [GELU, nearest x2 upsampling, 3x3 conv] -> GELU, 1x1 conv -> (N, C_out, H, W).
"""

from __future__ import annotations

import torch
from torch import nn


class ConvDecoder(nn.Module):
    def __init__(self, latent_dim: int, out_channels: int, size: tuple[int, int], channels: int):
        super().__init__()
        # A grid of ceil(size / 8), upsampled 8x and cropped to ``size``: any (rows, cols) works
        # (e.g. the 48 x 36 tactile maps of suite v1).
        self.channels, self.size = channels, (int(size[0]), int(size[1]))
        self.grid = (-(-self.size[0] // 8), -(-self.size[1] // 8))
        self.fc = nn.Linear(latent_dim, channels * self.grid[0] * self.grid[1])
        layers: list[nn.Module] = []
        for _ in range(3):
            layers += [nn.GELU(), nn.Upsample(scale_factor=2, mode="nearest"),
                       nn.Conv2d(channels, channels, 3, padding=1)]
        self.body = nn.Sequential(*layers, nn.GELU(), nn.Conv2d(channels, out_channels, 1))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = self.fc(z).view(z.shape[0], self.channels, *self.grid)  # (N, C, ceil(H/8), ceil(W/8))
        return self.body(x)[..., : self.size[0], : self.size[1]]  # (N, C_out, H, W)
