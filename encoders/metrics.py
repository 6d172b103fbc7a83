"""Image metrics of the auxiliary-prediction diagnostics: MSE, PSNR and SSIM (Gaussian window).

Images are (N, C, H, W) float with values in [0, data_range]; each function returns the mean over
the N images of the per-image value.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def _check_pair(pred: torch.Tensor, target: torch.Tensor) -> None:
    if pred.shape != target.shape or pred.ndim != 4:
        raise ValueError(f"expected two (N, C, H, W) tensors of one shape, found {tuple(pred.shape)} and "
                         f"{tuple(target.shape)}")


def mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error per pixel and channel."""
    _check_pair(pred, target)
    return (pred - target).pow(2).mean()


def psnr(pred: torch.Tensor, target: torch.Tensor, data_range: float = 1.0) -> torch.Tensor:
    """10 log10(data_range^2 / MSE) per image, averaged over images (identical images give +inf)."""
    _check_pair(pred, target)
    per_image = (pred - target).pow(2).flatten(1).mean(dim=1)  # (N,)
    return (10 * torch.log10(data_range**2 / per_image)).mean()


def gaussian_window(size: int, sigma: float) -> torch.Tensor:
    """(size, size) normalised 2-D Gaussian."""
    x = torch.arange(size, dtype=torch.float64) - (size - 1) / 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    g = g / g.sum()
    return g[:, None] * g[None, :]  # (size, size)


def ssim(pred: torch.Tensor, target: torch.Tensor, data_range: float = 1.0, window_size: int = 11,
         sigma: float = 1.5, k1: float = 0.01, k2: float = 0.03) -> torch.Tensor:
    """Structural similarity (Wang et al. 2004): local statistics under a Gaussian window (valid positions
    only, no padding), SSIM map averaged over positions and channels, then over images."""
    _check_pair(pred, target)
    N, C, H, W = pred.shape
    if H < window_size or W < window_size:
        raise ValueError(f"images {H}x{W} are smaller than the SSIM window {window_size}; pass a smaller window_size")
    window = gaussian_window(window_size, sigma).to(pred)[None, None].expand(C, 1, -1, -1)  # (C, 1, k, k)

    def blur(x):
        return F.conv2d(x, window, groups=C)  # (N, C, H-k+1, W-k+1)

    mu_x, mu_y = blur(pred), blur(target)
    var_x = blur(pred * pred) - mu_x**2
    var_y = blur(target * target) - mu_y**2
    cov = blur(pred * target) - mu_x * mu_y
    c1, c2 = (k1 * data_range) ** 2, (k2 * data_range) ** 2
    ssim_map = ((2 * mu_x * mu_y + c1) * (2 * cov + c2)) / ((mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2))
    return ssim_map.flatten(1).mean(dim=1).mean()
