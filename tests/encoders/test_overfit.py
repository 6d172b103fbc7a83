"""Tiny overfit runs: both stages' losses fall on a fixed batch."""

import torch

from encoders import build_stage1, save_model, stage1_loss, stage2_from_stage1, stage2_loss

from .conftest import make_batch


def _fit(model, loss_fn, batch, steps, lr):
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=lr)
    losses = []
    for step in range(steps):
        opt.zero_grad()
        loss, _ = loss_fn(model, batch, generator=torch.Generator().manual_seed(step))
        loss.backward()
        opt.step()
        losses.append(loss.item())
    return losses


def _learnable_batch(cfg):
    """Flat-coloured frames and uniform depth changes, one colour per sample and slot: a batch that a
    small decoder can fit in a few steps (random pixels would only let it learn their mean)."""
    batch = make_batch(cfg, batch_size=4)
    colours = batch["rgb"][:, :, :1, :1]  # (B, L, 1, 1, 3)
    batch["rgb"] = colours.expand_as(batch["rgb"]).contiguous()
    for side in ("left", "right"):
        delta = batch[f"delta_depth_{side}"]
        batch[f"delta_depth_{side}"] = delta[..., :1, :1].expand_as(delta).contiguous()
    return batch


def test_both_stages_overfit_a_batch(tmp_path, cfg):
    batch = _learnable_batch(cfg)
    stage1 = build_stage1(cfg)
    losses = _fit(stage1, stage1_loss, batch, steps=20, lr=1e-3)
    assert sum(losses[-3:]) / 3 < 0.75 * sum(losses[:3]) / 3, losses
    save_model(tmp_path / "s1", stage1, cfg, stage=1)
    stage2 = stage2_from_stage1(tmp_path / "s1").train()
    losses = _fit(stage2, stage2_loss, batch, steps=60, lr=2e-3)
    # a quarter down needs the decoders to read z: fitting the batch mean alone gives about -15 %
    assert sum(losses[-3:]) / 3 < 0.75 * sum(losses[:3]) / 3, losses
