"""The token whitening through which Stage II reads the frozen Stage I tokens (vtrl issue 11: the tokens are
dimensionally collapsed and the hidden variable lies in their small directions)."""

import numpy as np
import pytest
import torch

from encoders import Stage2Model, VTMuseEncoder, fit_token_whitening
from encoders.whitening import TokenWhitening

from .conftest import make_batch, tiny_config


def _collapsed_tokens(n=4000, dim=16, seed=0):
    """Tokens whose variance falls over 8 decades across directions, with a non-zero mean and a random basis."""
    g = np.random.default_rng(seed)
    basis, _ = np.linalg.qr(g.normal(size=(dim, dim)))
    std = np.logspace(0, -4, dim)  # (D,)
    x = 3.0 + (g.normal(size=(n, dim)) * std) @ basis.T  # (N, D)
    return torch.tensor(x, dtype=torch.float32), basis, std


def test_unfitted_whitening_is_the_identity_bit_for_bit():
    x = torch.randn(7, 5, 16)
    assert torch.equal(TokenWhitening(16)(x), x)


def test_it_runs_in_float32_under_autocast():
    """Under bf16 autocast (--amp bf16) the map stays float32: in bf16 the rounding of the centred tokens would be
    as large as the small directions it exists to keep."""
    x, _, _ = _collapsed_tokens(n=256)
    white = TokenWhitening(16)
    white.fit(x, 1e-6)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        y = white(x)
    assert y.dtype == torch.float32 and torch.equal(y, white(x))


def test_fit_against_an_independent_computation():
    """Direction i keeps variance g^2 lambda_i / (lambda_i + eps lambda_max), g^2 chosen so the total variance and
    the mean are unchanged: recomputed here with numpy's eigendecomposition of the covariance."""
    x, _, _ = _collapsed_tokens()
    eps = 1e-6
    white = TokenWhitening(16)
    summary = white.fit(x, eps)
    xd = x.double().numpy()
    lam = np.linalg.eigvalsh(np.cov(xd.T, bias=True))  # (D,) ascending
    floored = lam + eps * lam.max()
    gain2 = lam.sum() / (lam / floored).sum()
    y = white(x).double().numpy()
    found = np.linalg.eigvalsh(np.cov(y.T, bias=True))
    np.testing.assert_allclose(found, np.sort(gain2 * lam / floored), rtol=2e-3, atol=1e-9)
    np.testing.assert_allclose(y.mean(0), xd.mean(0), atol=1e-4)  # the mean stays
    assert np.trace(np.cov(y.T, bias=True)) == pytest.approx(lam.sum(), rel=1e-3)  # and the total variance
    assert summary == {"dim": 16, "tokens": 4000, "alive": int((lam >= 0.01 * lam.max()).sum()),
                       "total_variance": pytest.approx(lam.sum(), rel=1e-4)}
    assert torch.allclose(white.matrix, white.matrix.T)


def test_a_signal_in_a_small_direction_comes_out_at_full_scale():
    """The counterfactual the whitening exists for: a variable carried only by a direction with 1e-4 of the largest
    token's std is, after whitening, as large as the variables in the large directions."""
    x, basis, std = _collapsed_tokens()
    white = TokenWhitening(16)
    white.fit(x, 1e-10)
    y = white(x).double().numpy()
    along = (y - y.mean(0)) @ basis  # (N, D): each original direction's coordinate
    spread = along.std(0)
    assert spread[-1] / spread[0] == pytest.approx(1.0, rel=0.05)  # 1e-4 before
    assert std[-1] / std[0] == pytest.approx(1e-4)


def test_bad_fits_are_explained():
    white = TokenWhitening(16)
    with pytest.raises(ValueError, match=r"expected tokens \(N >= 2, 16\), found \(1, 16\)"):
        white.fit(torch.randn(1, 16), 1e-6)
    with pytest.raises(ValueError, match=r"found \(10, 8\)"):
        white.fit(torch.randn(10, 8), 1e-6)
    with pytest.raises(ValueError, match="eps must be > 0"):
        white.fit(torch.randn(10, 16), 0.0)
    assert torch.equal(white.matrix, torch.eye(16)) and not white.mean.any()  # nothing was changed
    with pytest.raises(ValueError, match="token_whitening must be >= 0"):
        tiny_config(token_whitening=-1.0)
    with pytest.raises(ValueError, match="nothing to fit"):
        fit_token_whitening(Stage2Model(tiny_config(token_whitening=0.0)), [make_batch(tiny_config())])


def test_stage2_fits_the_encoder_and_the_prior_reads_whitened_tokens():
    """fit_token_whitening fits both modalities on every slot's frame tokens; the prior, the posterior's masked
    visual tokens and the deployed encoder then read the whitened tokens, and mu_p changes with it."""
    cfg = tiny_config()
    torch.manual_seed(0)
    model = Stage2Model(cfg).train()
    batch = make_batch(cfg, batch_size=3, seed=5)
    before = model.eval().latents(batch)
    summary = fit_token_whitening(model.train(), [make_batch(cfg, batch_size=8, seed=s) for s in range(4)])
    assert model.training  # its mode is restored
    assert summary["visual"]["tokens"] == summary["tactile"]["tokens"] == 4 * 8 * cfg.window_length
    enc = model.encoder
    w = [make_batch(cfg, batch_size=8, seed=s) for s in range(4)]
    tactile = torch.cat([enc.tactile(b["tactile_left"].flatten(0, 1), b["tactile_right"].flatten(0, 1)) for b in w])
    expected = TokenWhitening(cfg.token_dim)
    expected.fit(tactile, cfg.token_whitening)
    assert torch.equal(enc.whiten_tactile.matrix, expected.matrix) and torch.equal(enc.whiten_tactile.mean, expected.mean)
    after = model.eval().latents(batch)
    assert not torch.allclose(after["mu_p"], before["mu_p"]) and not torch.allclose(after["mu_q"], before["mu_q"])
    deployed = VTMuseEncoder(cfg).eval()
    deployed.load_state_dict(enc.state_dict())
    torch.testing.assert_close(deployed.encode(batch), after["mu_p"].detach(), rtol=1e-5, atol=1e-5)
