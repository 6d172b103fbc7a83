"""The paper's losses, each a function of tensors.

Stage I: symmetric InfoNCE between synchronous visual and tactile tokens (L_cross), the same InfoNCE
between adjacent states s_i = Norm((v~_i + h~_i) / 2) (L_temp), and 1 - cosine between the states of two
random visual masks (L_cons). Stage II: closed-form KL between diagonal Gaussians.
With ``gather=True`` the negatives are every rank's samples (see ``distributed.py``): each rank scores
its own samples as queries against all ranks' samples as keys, so the mean of the ranks' losses is the
loss on the concatenated batch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from encoders.distributed import gather_with_grad


def _gathered(x: torch.Tensor, gather: bool) -> tuple[torch.Tensor, int]:
    return gather_with_grad(x) if gather else (x, 0)


def info_nce(queries: torch.Tensor, keys: torch.Tensor, offset: int, temperature: float) -> torch.Tensor:
    """-mean_b log softmax_b'(cos(q_b, k_b') / tau)[b + offset]; queries (B, D), keys (B_all, D)."""
    logits = F.normalize(queries, dim=-1) @ F.normalize(keys, dim=-1).T / temperature  # (B, B_all)
    targets = torch.arange(queries.shape[0], device=queries.device) + offset  # (B,)
    return F.cross_entropy(logits, targets)


def symmetric_info_nce(x: torch.Tensor, y: torch.Tensor, temperature: float, gather: bool = False) -> torch.Tensor:
    """Mean over the slot axis of 1/2 (l_{x->y} + l_{y->x}); x, y (B, S, D), positives share (b, slot)."""
    x_all, offset = _gathered(x, gather)  # (B_all, S, D)
    y_all, _ = _gathered(y, gather)  # (B_all, S, D)
    per_slot = [0.5 * (info_nce(x[:, i], y_all[:, i], offset, temperature)
                       + info_nce(y[:, i], x_all[:, i], offset, temperature)) for i in range(x.shape[1])]
    return torch.stack(per_slot).mean()


def state(v: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """s = Norm((v + h) / 2), L2 normalisation; (B, L, D) -> (B, L, D)."""
    return F.normalize((v + h) / 2, dim=-1)


def cross_modal_loss(v: torch.Tensor, h: torch.Tensor, temperature: float, gather: bool = False) -> torch.Tensor:
    """L_cross = 1/L sum_i 1/2 (l_{v->h}^(i) + l_{h->v}^(i)); v, h (B, L, D)."""
    return symmetric_info_nce(v, h, temperature, gather)


def temporal_contrast_loss(s: torch.Tensor, temperature: float, gather: bool = False) -> torch.Tensor:
    """L_temp = 1/(L-1) sum_i L_NCE(s_i, s_{i+1}), L_NCE the symmetric InfoNCE; s (B, L, D)."""
    return symmetric_info_nce(s[:, :-1], s[:, 1:], temperature, gather)


def mask_consistency_loss(s1: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
    """L_cons = 1 - 1/(BL) sum_{b,i} cos(s1_{b,i}, s2_{b,i}); s1, s2 (B, L, D)."""
    return 1 - F.cosine_similarity(s1, s2, dim=-1).mean()


def gaussian_kl_per_dim(mu_q: torch.Tensor, logvar_q: torch.Tensor, mu_p: torch.Tensor,
                        logvar_p: torch.Tensor) -> torch.Tensor:
    """KL(N(mu_q, sigma_q^2) || N(mu_p, sigma_p^2)) of each latent dimension (diagonal Gaussians): (B, Z) x 4 -> (B, Z)."""
    return 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) / logvar_p.exp() - 1)  # (B, Z)


def gaussian_kl(mu_q: torch.Tensor, logvar_q: torch.Tensor, mu_p: torch.Tensor, logvar_p: torch.Tensor) -> torch.Tensor:
    """KL(N(mu_q, sigma_q^2) || N(mu_p, sigma_p^2)), summed over the latent dimensions: (B, Z) x 4 -> (B,)."""
    return gaussian_kl_per_dim(mu_q, logvar_q, mu_p, logvar_p).sum(dim=-1)
