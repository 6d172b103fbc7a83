"""Encoder diagnostics, as the paper's auxiliary-prediction table: reconstruction quality of the masked
frames and of the depth changes on held-out windows, and a 2-D projection of the latents by task (the linear
probes of what a feature encodes: ``vtrl.probes``)."""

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
