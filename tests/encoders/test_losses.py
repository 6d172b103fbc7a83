"""Each loss against an independent computation: explicit loops, torch.distributions."""

import math

import torch
from torch.distributions import Normal, kl_divergence

from encoders.losses import cross_modal_loss, gaussian_kl, mask_consistency_loss, state, temporal_contrast_loss


def _cos(a, b):
    return float((a @ b) / (a.norm() * b.norm()))


def _nce_by_loops(x, y, tau):
    """-1/B sum_b log exp(sim(x_b, y_b)/tau) / sum_b' exp(sim(x_b, y_b')/tau)."""
    B = x.shape[0]
    total = 0.0
    for b in range(B):
        denom = sum(math.exp(_cos(x[b], y[c]) / tau) for c in range(B))
        total -= math.log(math.exp(_cos(x[b], y[b]) / tau) / denom)
    return total / B


def test_cross_modal_infonce_by_loops():
    v, h = torch.randn(5, 3, 8, dtype=torch.float64), torch.randn(5, 3, 8, dtype=torch.float64)
    expected = sum(0.5 * (_nce_by_loops(v[:, i], h[:, i], 0.07) + _nce_by_loops(h[:, i], v[:, i], 0.07))
                   for i in range(3)) / 3
    assert abs(cross_modal_loss(v, h, 0.07).item() - expected) < 1e-9


def test_temporal_contrast_by_loops():
    v, h = torch.randn(4, 5, 8, dtype=torch.float64), torch.randn(4, 5, 8, dtype=torch.float64)
    s = state(v, h)
    for b in range(4):
        for i in range(5):
            m = (v[b, i] + h[b, i]) / 2
            assert torch.allclose(s[b, i], m / m.norm())
    expected = sum(0.5 * (_nce_by_loops(s[:, i], s[:, i + 1], 0.1) + _nce_by_loops(s[:, i + 1], s[:, i], 0.1))
                   for i in range(4)) / 4
    assert abs(temporal_contrast_loss(s, 0.1).item() - expected) < 1e-9


def test_mask_consistency_by_loops():
    s1, s2 = torch.randn(3, 4, 6, dtype=torch.float64), torch.randn(3, 4, 6, dtype=torch.float64)
    expected = 1 - sum(_cos(s1[b, i], s2[b, i]) for b in range(3) for i in range(4)) / 12
    assert abs(mask_consistency_loss(s1, s2).item() - expected) < 1e-12
    assert abs(mask_consistency_loss(s1, s1).item()) < 1e-12


def test_gaussian_kl_matches_torch_distributions():
    mu_q, mu_p = torch.randn(4, 7, dtype=torch.float64), torch.randn(4, 7, dtype=torch.float64)
    lv_q, lv_p = torch.randn(4, 7, dtype=torch.float64), torch.randn(4, 7, dtype=torch.float64)
    expected = kl_divergence(Normal(mu_q, (0.5 * lv_q).exp()), Normal(mu_p, (0.5 * lv_p).exp())).sum(-1)
    assert torch.allclose(gaussian_kl(mu_q, lv_q, mu_p, lv_p), expected, atol=1e-12)
    assert torch.allclose(gaussian_kl(mu_q, lv_q, mu_q, lv_q), torch.zeros(4, dtype=torch.float64))



def _simulated_gather(wholes, rank):
    """``gather_with_grad`` on rank ``rank`` of 2 with 3 samples each: the whole batch its slice belongs to."""
    def gather(x):
        whole = next(w for w in wholes if w.shape[1:] == x.shape[1:] and torch.equal(w[3 * rank:3 * rank + 3], x))
        return whole, 3 * rank
    return gather


def test_gathered_negatives_give_the_loss_of_the_whole_batch(monkeypatch):
    """With ``gather=True`` each of 2 ranks scores its 3 samples against the 6 gathered ones (its positives at
    offset 3 x rank): the mean of the ranks' losses is the loss on the concatenated batch. The gather is
    simulated in one process (tests/encoders/test_distributed.py runs it on 2 processes)."""
    import encoders.losses as losses

    v, h = torch.randn(6, 3, 8, dtype=torch.float64), torch.randn(6, 3, 8, dtype=torch.float64)
    s = state(v, h)
    for loss, args, wholes in ((cross_modal_loss, (v, h), (v, h)),
                               (temporal_contrast_loss, (s,), (s[:, :-1], s[:, 1:]))):
        per_rank = []
        for rank in range(2):
            monkeypatch.setattr(losses, "gather_with_grad", _simulated_gather(wholes, rank))
            per_rank.append(loss(*[a[3 * rank:3 * rank + 3] for a in args], 0.1, gather=True).item())
        whole = loss(*args, 0.1).item()
        assert abs(sum(per_rank) / 2 - whole) < 1e-12, loss.__name__
        assert abs(per_rank[0] - loss(*[a[:3] for a in args], 0.1).item()) > 1e-3  # the extra negatives count
