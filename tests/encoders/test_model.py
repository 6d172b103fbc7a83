"""Stage I and II models: shapes, masks, where gradients go, what the prior sees, the two encode paths."""

import pytest
import torch
from torch.distributions import Normal, kl_divergence

from encoders import Stage1Model, Stage2Model, VTMuseEncoder, random_patch_masks, stage1_loss, stage2_loss

from .conftest import make_batch, tiny_config


class Indexable:
    """Anything with __getitem__ (a TensorDict, say) is a valid batch."""

    def __init__(self, data):
        self._data = data

    def __getitem__(self, key):
        return self._data[key]


def test_stage1_loss_terms_and_ablation():
    """L = lambda_cross L_cross + lambda_temp L_temp + lambda_cons L_cons, with three different weights so that
    a swapped weight shows."""
    cfg = tiny_config(lambda_cross=0.3, lambda_temp=1.7, lambda_cons=2.9)
    batch = make_batch(cfg)
    loss, logs = stage1_loss(Stage1Model(cfg), Indexable(batch))
    assert set(logs) == {"cross", "temp", "cons", "loss"}
    assert abs(logs["loss"] - (0.3 * logs["cross"] + 1.7 * logs["temp"] + 2.9 * logs["cons"])) < 1e-5
    assert abs(loss.item() - logs["loss"]) < 1e-6
    _, logs = stage1_loss(Stage1Model(tiny_config(temporal_contrast=False)), batch)
    assert "temp" not in logs


def test_patch_masks_are_independent_and_sized(cfg):
    keep1, keep2 = random_patch_masks(cfg, 4, torch.Generator().manual_seed(0))
    assert keep1.shape == keep2.shape == (4, cfg.window_length, 2)
    assert not torch.equal(keep1, keep2)
    assert (keep1.diff(dim=-1) > 0).all()


def test_stage2_shapes_and_targets(cfg):
    batch = make_batch(cfg, batch_size=3)
    out = Stage2Model(cfg)(batch)
    K, n = cfg.num_masked, cfg.num_visible
    assert out["mu_p"].shape == out["mu_q"].shape == out["z"].shape == (3, cfg.latent_dim)
    assert out["rgb"].shape == out["rgb_target"].shape == (3, K, 3, 16, 16)
    assert out["depth"].shape == out["depth_target"].shape == (3, K, 2, 8, 8)
    assert torch.equal(out["rgb_target"][:, -1], batch["rgb"][:, -1].permute(0, 3, 1, 2).float() / 255)
    depth_change = batch["tactile_depth_left"][:, n:] - batch["tactile_depth_left"][:, n - 1:-1]
    assert torch.allclose(out["depth_target"][:, :, 0], depth_change)


def test_stage2_ablations_drop_their_heads():
    batch = make_batch(tiny_config())
    no_rgb = Stage2Model(tiny_config(rgb_reconstruction=False))
    assert no_rgb.rgb_decoder is None and "rgb" not in stage2_loss(no_rgb, batch)[1]
    no_depth = Stage2Model(tiny_config(depth_prediction=False))
    batch_without_depth = {k: v for k, v in batch.items() if not k.startswith("delta")}
    assert "depth" not in stage2_loss(no_depth, batch_without_depth)[1]
    with pytest.raises(ValueError, match="no Stage II"):
        Stage2Model(tiny_config(stage1_only=True))


def test_stage2_loss_is_the_weighted_sum():
    """L = lambda_I L_rgb + lambda_D L_depth + beta KL, three different weights; each term recomputed by hand:
    per-frame squared errors summed over pixels, averaged over the (B=4, K=2) masked frames, and the KL of
    torch.distributions averaged over the batch."""
    cfg = tiny_config(lambda_rgb=0.7, lambda_depth=2.3, beta=0.05)
    model = Stage2Model(cfg)
    batch = make_batch(cfg)
    loss, logs = stage2_loss(model, batch, generator=torch.Generator().manual_seed(1))
    out = model(batch, latent="posterior", generator=torch.Generator().manual_seed(1))
    rgb = sum(((out["rgb"][b, j] - out["rgb_target"][b, j]) ** 2).sum() for b in range(4) for j in range(2)) / 8
    depth = sum(((out["depth"][b, j] - out["depth_target"][b, j]) ** 2).sum() for b in range(4) for j in range(2)) / 8
    kl = kl_divergence(Normal(out["mu_q"], (0.5 * out["logvar_q"]).exp()),
                       Normal(out["mu_p"], (0.5 * out["logvar_p"]).exp())).sum(-1).mean()
    for name, value in (("rgb", rgb), ("depth", depth), ("kl", kl)):
        assert abs(value.item() - logs[name]) <= 1e-4 * max(1.0, abs(value.item())), name
    expected = 0.7 * rgb + 2.3 * depth + 0.05 * kl
    assert abs(loss.item() - expected.item()) <= 1e-4 * abs(expected.item()) and logs["loss"] == loss.item()


def _depth_loss_by_loops(out, batch, n, in_contact):
    """1/(B K) sum_{b, j} sum_{pad, pixel} m (dD^ - dD)^2, m from the depth maps pixel by pixel."""
    total = 0.0
    for b in range(4):
        for j in range(2):
            for pad, side in enumerate(("left", "right")):
                before, after = batch[f"tactile_depth_{side}"][b, n + j - 1], batch[f"tactile_depth_{side}"][b, n + j]
                for r in range(before.shape[0]):
                    for c in range(before.shape[1]):
                        if in_contact and not (before[r, c] > 0 and after[r, c] > 0):
                            continue
                        target = float(after[r, c] - before[r, c])
                        total += (out["depth"][b, j, pad, r, c].item() - target) ** 2
    return total / 8


@pytest.mark.parametrize("in_contact", [True, False])
def test_depth_loss_sums_the_change_of_an_existing_contact(in_contact):
    """Default: only pixels in contact in both slots of a change count (contact made or lost does not);
    depth_change_in_contact=False is the paper's sum over every pixel."""
    cfg = tiny_config(depth_change_in_contact=in_contact)
    batch = make_batch(cfg)
    for side in ("left", "right"):  # contact made, lost and absent on some pixels
        d = batch[f"tactile_depth_{side}"]
        d[d < 0.4] = 0.0
        batch[f"delta_depth_{side}"] = d[:, 1:] - d[:, :-1]
    model = Stage2Model(cfg)
    _, logs = stage2_loss(model, batch, generator=torch.Generator().manual_seed(1))
    out = model(batch, generator=torch.Generator().manual_seed(1))
    expected = _depth_loss_by_loops(out, batch, cfg.num_visible, in_contact)
    assert abs(logs["depth"] - expected) < 1e-4 * expected
    everywhere = _depth_loss_by_loops(out, batch, cfg.num_visible, False)
    assert (expected < 0.9 * everywhere) if in_contact else expected == pytest.approx(everywhere)


def test_stage2_gradients_skip_the_frozen_frame_encoders(cfg):
    model = Stage2Model(cfg).train()
    assert not model.encoder.visual.training and model.posterior.training
    stage2_loss(model, make_batch(cfg))[0].backward()
    for name, p in model.named_parameters():
        frozen = name.startswith(("encoder.visual.", "encoder.tactile."))
        assert (p.grad is None) == frozen, name
        assert p.requires_grad != frozen, name


def test_the_prior_never_sees_the_masked_frames(cfg):
    batch = make_batch(cfg)
    changed = {**batch, "rgb": batch["rgb"].clone()}
    changed["rgb"][:, cfg.num_visible:] = 255 - changed["rgb"][:, cfg.num_visible:]
    encoder = VTMuseEncoder(cfg).eval()
    assert torch.equal(encoder.encode(batch), encoder.encode(changed))
    model = Stage2Model(cfg).eval()
    a, b = model(batch, latent="prior"), model(changed, latent="prior")
    assert torch.equal(a["mu_p"], b["mu_p"]) and torch.equal(a["logvar_p"], b["logvar_p"])
    assert not torch.equal(a["mu_q"], b["mu_q"])  # the privileged posterior does see them
    visible = {**batch, "rgb": batch["rgb"].clone()}
    visible["rgb"][:, 0] = 255 - visible["rgb"][:, 0]
    assert not torch.equal(encoder.encode(batch), encoder.encode(visible))


@pytest.mark.parametrize("model_class", [VTMuseEncoder, Stage1Model])
def test_encode_equals_encode_tokens_of_encode_frames(cfg, model_class):
    encoder = model_class(cfg).eval()
    batch = make_batch(cfg, batch_size=3)
    frames = [encoder.encode_frames(batch["rgb"][:, i], batch["tactile_left"][:, i], batch["tactile_right"][:, i])
              for i in range(cfg.window_length)]
    visual = torch.stack([f[0] for f in frames], dim=1)  # (B, L, D)
    tactile = torch.stack([f[1] for f in frames], dim=1)  # (B, L, D)
    mu = encoder.encode(Indexable(batch))
    assert mu.dtype == torch.float32 and mu.shape == (3, encoder.feature_dim) and not mu.requires_grad
    assert torch.equal(mu, encoder.encode_tokens(visual, tactile, batch["task_id"]))


def test_bad_windows_are_explained(cfg):
    encoder = VTMuseEncoder(cfg).eval()
    batch = make_batch(cfg)
    with pytest.raises(KeyError, match="lacks 'tactile_left'"):
        encoder.encode({k: v for k, v in batch.items() if k != "tactile_left"})
    with pytest.raises(ValueError, match=r"'rgb': expected \(B, 5, 16, 16, 3\) torch.uint8, found"):
        encoder.encode({**batch, "rgb": batch["rgb"].float()})
    with pytest.raises(ValueError, match=r"task_id must be in \[0, num_tasks=4\)"):
        encoder.encode({**batch, "task_id": batch["task_id"] + 4})
