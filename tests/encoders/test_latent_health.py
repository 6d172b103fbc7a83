"""The collapse diagnostics of Stage II (vtrl issue 11: a mu_p that was a fixed pattern plus a 0.5 %
signal reached the policy as a near-constant vector). Training a tiny encoder and probing its mu_p:
tests/recipes/test_pretrain_health.py."""

import pytest
import torch

from encoders import Stage2Model, latent_diagnostics, prior_fit_loss, stage2_loss
from encoders.losses import gaussian_kl_per_dim

from .conftest import make_batch


class _FixedLatents(torch.nn.Module):
    """Stands in for a Stage2Model whose latents are given tensors."""

    def __init__(self, **latents):
        super().__init__()
        self.out = latents

    def latents(self, batch):
        return {k: v[batch] for k, v in self.out.items()}


def _gaussians(mu_p, mu_q, n=64, z=8):
    return dict(mu_p=mu_p, logvar_p=torch.full((n, z), -2.0), mu_q=mu_q, logvar_q=torch.full((n, z), -3.0))


def test_diagnostics_flag_a_near_constant_prior():
    """A fixed pattern plus a 0.5 % signal (the issue's mu_p) fails the 0.1 x |mu_p| target and has no
    active units; a feature that varies at unit scale passes, with every unit active."""
    g = torch.Generator().manual_seed(0)
    pattern = torch.randn(8, generator=g)  # (Z,)
    varied = torch.randn(64, 8, generator=g)  # (N, Z)
    constant = pattern + 0.005 * torch.randn(64, 8, generator=g)  # (N, Z)
    index = torch.arange(64)
    bad = latent_diagnostics(_FixedLatents(**_gaussians(constant, constant)), [index[:32], index[32:]])
    good = latent_diagnostics(_FixedLatents(**_gaussians(varied, varied + 0.1)), [index[:32], index[32:]])
    assert bad["mu_p_std_ratio"] < 0.01 and bad["active_units"] == 0 and bad["active_units_prior"] == 0
    assert good["mu_p_std_ratio"] > 0.5 and good["active_units"] == 8 and good["active_units_prior"] == 8
    # KL per dimension: the closed form averaged over windows, one value per dimension
    g2 = _gaussians(varied, varied + 0.1)
    expected = gaussian_kl_per_dim(g2["mu_q"], g2["logvar_q"], g2["mu_p"], g2["logvar_p"]).mean(0)  # (Z,)
    torch.testing.assert_close(torch.tensor(good["kl_per_dim_values"]), expected, atol=1e-5, rtol=0)
    assert good["kl_per_dim"] == pytest.approx(expected.mean().item(), abs=1e-6)


def test_diagnostics_need_several_windows():
    one = _gaussians(torch.zeros(1, 8), torch.zeros(1, 8), n=1)
    with pytest.raises(ValueError, match=">= 2 windows"):
        latent_diagnostics(_FixedLatents(**one), [torch.arange(1)])


def test_prior_fit_trains_only_the_prior(cfg):
    """prior_fit_loss is beta KL(q || p) of the same latents, with gradients into the prior's layers alone."""
    model = Stage2Model(cfg).train()
    batch = make_batch(cfg, batch_size=4)
    loss, logs = prior_fit_loss(model, batch)
    loss.backward()
    with_grad = {n for n, p in model.named_parameters() if p.grad is not None}
    assert with_grad == {n for n, _ in model.named_parameters() if n.startswith("encoder.prior.")}
    assert all(model.get_parameter(n).grad.abs().sum() > 0 for n in with_grad if n.endswith("head.weight"))
    _, joint = stage2_loss(model, batch, generator=torch.Generator().manual_seed(0))
    assert logs["kl"] == pytest.approx(joint["kl"], rel=1e-5) and loss.item() == pytest.approx(cfg.beta * logs["kl"])
