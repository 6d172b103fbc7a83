"""A trained tiny encoder's deployed feature mu_p varies with the window and encodes what it shows
(vtrl issue 11: on LiftBottle mu_p was a fixed pattern plus a 0.5 % signal)."""

import pytest
import torch

from encoders import (build_stage1, latent_diagnostics, prior_fit_loss, save_model, stage1_loss,
                      stage2_from_stage1, stage2_loss)
from recipes.pretrain import Args
from ..encoders.conftest import tiny_config
from ..vtrl.test_ridge_probe import ridge_r2


def contact_windows(cfg, n: int, seed: int) -> tuple[dict, torch.Tensor]:
    """Synthetic windows with a contact that deepens, holds or releases: both pads' gels show a blob
    whose brightness and depth follow the indentation d (mm, in [0, 1]); the camera shows a square at
    a random height and, along its top rows, the squeeze (a bar of length d). Returns the window batch
    and each window's current indentation d_L (n,)."""
    g = torch.Generator().manual_seed(seed)
    L, S, (h, w) = cfg.window_length, cfg.image_size, cfg.tactile_size
    start = torch.rand(n, 1, generator=g) * 1.5 - 0.5
    slope = torch.rand(n, 1, generator=g) * 0.6 - 0.2
    d = (start + slope * torch.arange(L)).clamp(0, 1)  # (n, L)
    yy, xx = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    blob = torch.exp(-((yy - (h - 1) / 2) ** 2 + (xx - (w - 1) / 2) ** 2) / (2 * (h / 4) ** 2))  # (h, w)
    depth = d[..., None, None] * blob  # (n, L, h, w)

    def gel(depth_map, tint):  # (n, L, h, w) -> (n, L, h, w, 3) uint8
        noise = 4 * torch.randn(*depth_map.shape, 3, generator=g)
        return (60 + 180 * depth_map[..., None] * torch.tensor(tint) + noise).clamp(0, 255).to(torch.uint8)

    rows = (torch.rand(n, 1, generator=g) * 0.5 + 0.25 + 0.05 * torch.arange(L)) * (S - 4)  # (n, L)
    rgb = torch.full((n, L, S, S, 3), 40, dtype=torch.uint8)
    top = rows.long().clamp(0, S - 4)  # (n, L)
    inside = (torch.arange(S)[None, None] >= top[..., None]) & (torch.arange(S)[None, None] < top[..., None] + 4)  # (n, L, S)
    rgb[..., S // 2 - 2 : S // 2 + 2, :] = torch.where(inside[..., None, None], 220, 40).to(torch.uint8)
    squeeze = torch.arange(S)[None, None] < (d * S).round()[..., None]  # (n, L, S)
    rgb[:, :, :3] = torch.where(squeeze[:, :, None, :, None], 250, rgb[:, :, :3]).to(torch.uint8)
    delta = depth[:, 1:] - depth[:, :-1]  # (n, L-1, h, w)
    batch = {"rgb": rgb, "tactile_left": gel(depth, [1.0, 0.6, 0.3]), "tactile_right": gel(depth.flip(-1), [0.3, 0.6, 1.0]),
             "tactile_depth_left": depth, "tactile_depth_right": depth.flip(-1),
             "delta_depth_left": delta, "delta_depth_right": delta.flip(-1), "task_id": torch.zeros(n, dtype=torch.int64)}
    return batch, d[:, -1]


def _train(model, loss_fn, windows, steps, generator, prior_fit_steps=0):
    """AdamW and a gradient clip at 1, as recipes/pretrain; the last ``prior_fit_steps`` fit only the prior."""
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=1e-3, weight_decay=0.05)
    n = len(windows["task_id"])
    for step in range(steps):
        pick = torch.randint(n, (16,), generator=generator)
        fn = prior_fit_loss if step >= steps - prior_fit_steps else loss_fn
        loss, _ = fn(model, {k: v[pick] for k, v in windows.items()}, generator=generator)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """The tiny encoder trained as recipes/pretrain does: both stages, Stage II's last quarter fitting
    only the prior (Args.prior_fit_fraction)."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = tiny_config()
    train, y_train = contact_windows(cfg, 512, seed=0)
    test, y_test = contact_windows(cfg, 256, seed=1)
    g = torch.Generator().manual_seed(0)
    stage1 = build_stage1(cfg)
    _train(stage1, stage1_loss, train, 20, g)
    folder = save_model(tmp_path_factory.mktemp("health") / "s1", stage1, cfg, stage=1)
    stage2 = stage2_from_stage1(folder).train()
    _train(stage2, stage2_loss, train, 200, g, prior_fit_steps=round(Args.prior_fit_fraction * 200))
    return stage2.eval(), (train, y_train), (test, y_test)


@pytest.mark.slow
def test_prior_mean_varies_across_windows(trained):
    """mu_p's per-dimension std across held-out windows is at least a tenth of its mean magnitude (the
    issue's target): a prior that outputs one fixed pattern fails this."""
    model, _, (test, _) = trained
    diag = latent_diagnostics(model, [test])
    assert diag["mu_p_std_ratio"] >= 0.1, diag


@pytest.mark.slow
def test_prior_mean_encodes_the_indentation(trained):
    """A ridge probe of mu_p recovers the current indentation on held-out windows with R^2 >= 0.9 (the
    issue's target; about 0.98 here): it is a deterministic function of the current gel images, which
    the prior sees, and the reconstructed camera frames show it, so the posterior encodes it."""
    model, (train, y_train), (test, y_test) = trained
    with torch.no_grad():
        mu_train, mu_test = model.latents(train)["mu_p"], model.latents(test)["mu_p"]  # (N, Z)
    assert ridge_r2(mu_train, y_train, mu_test, y_test, alpha=1.0) >= 0.9
