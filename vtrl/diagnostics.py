"""Encoder diagnostics, as the paper's auxiliary-prediction table: reconstruction quality of the masked
frames and of the depth changes on held-out windows, a 2-D projection of the latents by task, and a
linear (ridge) probe of what a feature encodes."""

from __future__ import annotations

from pathlib import Path

import torch
from matplotlib.figure import Figure

from encoders import Stage2Model, mse, psnr, ssim


@torch.no_grad()
def reconstruction_metrics(model: Stage2Model, batches: list) -> dict[str, float]:
    """PSNR, SSIM and MSE of the reconstructed masked frames and MSE of the predicted depth changes,
    with z = mu_p (the deployed prior), over window batches."""
    was_training = model.training
    model.eval()
    preds, targets, d_preds, d_targets = [], [], [], []
    for batch in batches:
        out = model(batch, latent="prior")
        if "rgb" in out:
            preds.append(out["rgb"].flatten(0, 1))  # (B*K, 3, S, S)
            targets.append(out["rgb_target"].flatten(0, 1))
        if "depth" in out:
            d_preds.append(out["depth"].flatten(0, 1))  # (B*K, 2, h, w): both pads as channels
            d_targets.append(out["depth_target"].flatten(0, 1))
    model.train(was_training)
    metrics = {}
    if preds:
        p, t = torch.cat(preds), torch.cat(targets)
        metrics.update({"rgb_psnr": psnr(p, t).item(), "rgb_ssim": ssim(p, t).item(), "rgb_mse": mse(p, t).item()})
    if d_preds:
        metrics["depth_change_mse"] = mse(torch.cat(d_preds), torch.cat(d_targets)).item()
    return metrics


@torch.no_grad()
def latent_projection(features: torch.Tensor, task_ids: torch.Tensor, tasks: list[str], path: str | Path) -> Path:
    """Scatter of the first two principal components of ``features`` (N, D), coloured by task, as a PNG."""
    centred = features - features.mean(0, keepdim=True)
    _, _, v = torch.pca_lowrank(centred, q=2, center=False)
    xy = centred @ v[:, :2]  # (N, 2)
    fig = Figure(figsize=(5, 4), dpi=120)
    ax = fig.subplots()
    for i, name in enumerate(tasks):
        sel = task_ids == i
        if sel.any():
            ax.scatter(xy[sel, 0], xy[sel, 1], s=8, label=name, alpha=0.7)
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    ax.set_title("VT-MUSE latents (held-out windows)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    return path


def ridge_r2(x_train: torch.Tensor, y_train: torch.Tensor, x_test: torch.Tensor, y_test: torch.Tensor,
             alpha: float = 1.0) -> float:
    """Closed-form ridge probe: R^2 on the test rows of a linear map fitted on the train rows.

    Features are standardised with the train rows' mean and std (so ``alpha`` means the same for every
    feature's scale; constant features become 0), the target is centred on the train mean, and
    ``w = (X^T X + alpha I)^-1 X^T y``. R^2 = 1 - SS_res / SS_tot about the test rows' own mean, so 0 is
    predicting the test mean and a probe can score below 0. x (N, D), y (N,); computed in float64.
    """
    for name, x, y in (("train", x_train, y_train), ("test", x_test, y_test)):
        if x.ndim != 2 or y.shape != x.shape[:1]:
            raise ValueError(f"{name}: expected x (N, D) and y (N,), found {tuple(x.shape)} and {tuple(y.shape)}")
    if x_train.shape[1] != x_test.shape[1] or len(y_test) < 2:
        raise ValueError(f"expected train and test features of one width and >= 2 test rows, found "
                         f"{tuple(x_train.shape)} and {tuple(x_test.shape)}")
    x_train, x_test, y_train, y_test = (t.double() for t in (x_train, x_test, y_train, y_test))
    mean, std = x_train.mean(0), x_train.std(0, unbiased=False)
    std = torch.where(std > 1e-12, std, torch.ones_like(std))  # (D,)
    a, b = (x_train - mean) / std, (x_test - mean) / std  # (N, D), (M, D)
    gram = a.T @ a + alpha * torch.eye(a.shape[1], dtype=a.dtype)  # (D, D)
    w = torch.linalg.solve(gram, a.T @ (y_train - y_train.mean()))  # (D,)
    residual = y_test - (b @ w + y_train.mean())  # (M,)
    total = (y_test - y_test.mean()).pow(2).sum()
    return float(1 - residual.pow(2).sum() / total.clamp_min(1e-300))
