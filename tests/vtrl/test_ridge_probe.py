"""The closed-form ridge probe of vtrl.probes (``ridge_predict``), scored by its R^2 on held-out rows."""

import pytest
import torch

from vtrl.probes import ridge_predict


def ridge_r2(x_train, y_train, x_test, y_test, alpha: float = 1.0) -> float:
    """R^2 on the test rows (N, D), (N,) of the ridge map fitted on the train rows: 1 - SS_res / SS_tot about the
    test rows' own mean (0 is predicting that mean; below 0 is worse)."""
    residual = y_test.double() - ridge_predict(x_train, y_train[:, None], [alpha], x_test)[0, :, 0]  # (M,)
    return float(1 - residual.pow(2).sum() / (y_test.double() - y_test.double().mean()).pow(2).sum())


def _data(n, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 6, generator=g) * torch.tensor([1.0, 10.0, 0.01, 1.0, 1.0, 1.0])  # (n, 6) mixed scales
    return x, g


def test_a_linear_target_is_recovered_and_noise_is_not():
    x, g = _data(400, 0)
    xt, _ = _data(200, 1)
    w = torch.tensor([0.5, 0.0, 30.0, -1.0, 0.0, 0.2])  # the 0.01-scale feature matters most
    assert ridge_r2(x, x @ w + 3.0, xt, xt @ w + 3.0, alpha=1e-3) > 0.999
    noise, noise_test = torch.randn(400, generator=g), torch.randn(200, generator=g)
    assert ridge_r2(x, noise, xt, noise_test, alpha=1.0) < 0.05


def test_constant_features_are_ignored_and_shapes_checked():
    x, _ = _data(100, 0)
    x = torch.cat([x, torch.full((100, 1), 7.0)], dim=1)  # (n, 7): one constant column
    y = x[:, 0] * 2
    assert ridge_r2(x[:60], y[:60], x[60:], y[60:], alpha=1e-3) == pytest.approx(1.0, abs=1e-4)
    with pytest.raises(ValueError, match=r"ridge_predict: expected x \(N, D\), .* found \(100, 7\), \(5, 1\) and"):
        ridge_predict(x, y[:5, None], [1.0], x)
