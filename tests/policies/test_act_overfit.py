"""The loss falls on a fixed synthetic batch (the network can learn at all)."""

import pytest
import torch

from tests.policies.tiny_act import dataset_stats, tiny_policy, training_batch


def _overfit(variant: str, steps: int) -> tuple[list[float], list[float], float]:
    """(total losses, L1 losses, L1 of the eval-mode prediction with z = 0) after ``steps`` AdamW steps."""
    policy = tiny_policy(variant, dropout=0.0)
    batch = training_batch(policy.config, batch=2, n_pad=1, seed=3)
    actions, proprio = batch["action"][:, :-1].reshape(-1, 7), batch["proprio"]
    stats = dataset_stats(policy.config)  # images and vt_feature: any fixed statistics
    stats["proprio"] = {"mean": proprio.mean(0), "std": proprio.std(0)}  # those of the "dataset", as BC computes them
    stats["action"] = {"mean": actions.mean(0), "std": actions.std(0)}
    policy.set_normalization(stats)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-3, weight_decay=1e-4)
    losses, l1 = [], []
    for _ in range(steps):
        loss, logs = policy(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(logs["loss"])
        l1.append(logs["l1_loss"])
    policy.eval()
    predicted = policy.action_normalizer.normalize(policy.predict_chunk(batch))
    target = policy.action_normalizer.normalize(batch["action"])
    return losses, l1, (predicted - target)[:, :-1].abs().mean().item()


def test_loss_falls_on_a_fixed_batch():
    losses, l1, _ = _overfit("act-vt-muse", steps=40)
    assert losses[-1] < 0.2 * losses[0], losses[::10]  # the KL term collapses first (weight 10)
    assert l1[-1] < 0.9 * l1[0], l1[::10]


@pytest.mark.slow
def test_overfit_fixed_batch(variant):
    _, l1, eval_l1 = _overfit(variant, steps=150)
    assert l1[-1] < 0.4 * l1[0], l1[::15]
    assert eval_l1 < 0.5 * l1[0]  # z = 0 at inference fits too
