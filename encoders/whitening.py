"""`TokenWhitening`: a fixed affine map that flattens the spectrum of the frozen Stage I tokens before
Stage II reads them (``VTMuseConfig.token_whitening``, a departure; the measurement is beside that field).

With Sigma = U diag(lambda) U^T the tokens' covariance and m their mean, fitted once on pretraining windows
when Stage II starts:

    x_w = (x - m) W + m,   W = g U diag((lambda + eps lambda_max)^(-1/2)) U^T,
    g^2 = sum_i lambda_i / sum_i lambda_i / (lambda_i + eps lambda_max)

Direction i keeps variance g^2 lambda_i / (lambda_i + eps lambda_max): the same for every direction well
above eps lambda_max, damped below it (eps keeps numerical noise from being amplified). The mean and the
total variance stay as they were, so the learned embeddings added to the tokens keep their relative scale.
Unfitted, the map is the identity (exactly: the paper's encoder).
"""

from __future__ import annotations

import torch
from torch import nn

#: A direction counts as "alive" in :meth:`TokenWhitening.fit`'s summary when its variance is at least this
#: share of the largest one.
ALIVE_SHARE = 0.01


class TokenWhitening(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))  # m (D,)
        self.register_buffer("matrix", torch.eye(dim))  # W (D, D), symmetric

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., D) float32, outside any autocast: the small directions it scales up would drown in
        bfloat16's rounding (relative 4e-3; all but a dozen directions have under 1e-2 of the largest's std)."""
        with torch.autocast(x.device.type, enabled=False):
            return (x.float() - self.mean) @ self.matrix + self.mean

    @torch.no_grad()
    def fit(self, tokens: torch.Tensor, eps: float) -> dict:
        """Fit m and W on tokens (N, D); ``eps`` > 0 the floor relative to the largest eigenvalue. -> a
        summary of the tokens' spectrum before the fit (``alive``: directions above ``ALIVE_SHARE`` of the
        largest, of ``dim``)."""
        D = self.mean.shape[0]
        if tokens.ndim != 2 or tokens.shape[1] != D or tokens.shape[0] < 2:
            raise ValueError(f"token whitening: expected tokens (N >= 2, {D}), found {tuple(tokens.shape)}; "
                             f"fit on a batch of windows' frame tokens")
        if not eps > 0:
            raise ValueError(f"token whitening: eps must be > 0 (relative eigenvalue floor), found {eps}; "
                             f"leave the whitening unfitted for the paper's encoder")
        x = tokens.double()
        mean = x.mean(0)  # (D,)
        lam, U = torch.linalg.eigh((x - mean).T @ (x - mean) / x.shape[0])  # (D,), (D, D)
        lam = lam.clamp_min(0.0)
        floored = lam + eps * lam.max()  # (D,)
        gain = (lam.sum() / (lam / floored).sum()).sqrt()
        self.mean.copy_(mean.to(self.mean))
        self.matrix.copy_((U * (gain * floored.rsqrt())) @ U.T)  # U diag(g floored^-1/2) U^T
        return {"dim": D, "tokens": int(x.shape[0]), "alive": int((lam >= ALIVE_SHARE * lam.max()).sum()),
                "total_variance": lam.sum().item()}
