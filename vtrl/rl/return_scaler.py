"""Reward scaling for PPO: rewards divided by the running std of the discounted return (Gymnasium's and SB3's
``NormalizeReward``, as ResiP), clipped; its statistics are saved with the trainer's state."""

from __future__ import annotations

import numpy as np
import torch

from vtrl.policies.normalization import RunningMeanStd


class ReturnScaler:
    """r -> r / std(G), G the per-env discounted return so far (reset at episode ends), clipped to +-clip."""

    def __init__(self, gamma: float, num_envs: int, clip: float = 10.0, eps: float = 1e-8):
        self.gamma, self.clip, self.eps = gamma, clip, eps
        self.rms = RunningMeanStd((), dtype=torch.float64, count=1e-4)  # SB3's VecNormalize start
        self.returns = np.zeros(num_envs)

    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """``reward``, ``done``: (E, T, 1), time along dim 1 -> scaled rewards (E, T, 1)."""
        r, d = reward[..., 0].double().cpu().numpy(), done[..., 0].cpu().numpy()  # (E, T)
        seen = np.empty_like(r)
        for t in range(r.shape[1]):
            self.returns = self.returns * self.gamma + r[:, t]
            seen[:, t] = self.returns
            self.returns[d[:, t]] = 0.0
        self.rms.update(torch.from_numpy(seen))
        scaled = np.clip(r / np.sqrt(self.rms.var.item() + self.eps), -self.clip, self.clip)
        return torch.as_tensor(scaled, dtype=reward.dtype, device=reward.device)[..., None]

    def state(self) -> dict:
        return {key: value.item() for key, value in self.rms.state_dict().items()}  # mean, var, count

    def load(self, state: dict) -> None:
        self.rms.load_state_dict({key: torch.tensor(float(value), dtype=torch.float64) for key, value in state.items()})
