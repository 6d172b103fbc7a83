"""MSE, PSNR and SSIM against hand computations."""

import math

import torch

from encoders import mse, psnr, ssim
from encoders.metrics import gaussian_window


def _ssim_by_loops(x, y, size, sigma, data_range=1.0):
    w = gaussian_window(size, sigma)
    c1, c2 = (0.01 * data_range) ** 2, (0.03 * data_range) ** 2
    H, W = x.shape
    values = []
    for i in range(H - size + 1):
        for j in range(W - size + 1):
            px, py = x[i:i + size, j:j + size].double(), y[i:i + size, j:j + size].double()
            mx, my = (w * px).sum(), (w * py).sum()
            vx, vy = (w * (px - mx) ** 2).sum(), (w * (py - my) ** 2).sum()
            cxy = (w * (px - mx) * (py - my)).sum()
            values.append(((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2)))
    return sum(values) / len(values)


def test_ssim_matches_a_hand_computation():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(1, 1, 6, 7, generator=g)
    y = (x + 0.2 * torch.rand(1, 1, 6, 7, generator=g)).clamp(0, 1)
    expected = _ssim_by_loops(x[0, 0], y[0, 0], size=3, sigma=1.0)
    assert abs(ssim(x, y, window_size=3, sigma=1.0).item() - expected.item()) < 1e-5


def test_ssim_of_identical_images_is_one_and_channels_average():
    x = torch.rand(2, 3, 16, 16)
    assert abs(ssim(x, x).item() - 1.0) < 1e-5
    y = x.clone()
    y[:, 1] = torch.rand(2, 16, 16)
    per_channel = [ssim(x[:, c:c + 1], y[:, c:c + 1]).item() for c in range(3)]
    assert abs(ssim(x, y).item() - sum(per_channel) / 3) < 1e-5


def test_mse_and_psnr():
    x = torch.zeros(2, 1, 4, 4)
    y = torch.full((2, 1, 4, 4), 0.1)
    assert abs(mse(x, y).item() - 0.01) < 1e-7
    assert abs(psnr(x, y).item() - 20.0) < 1e-4
    assert abs(psnr(x * 255, y * 255, data_range=255.0).item() - 20.0) < 1e-4
    assert math.isinf(psnr(x, x).item())
