"""ACT's temporal ensembling: a chunk is predicted at every step and the action executed at step t is
the weighted mean of every prediction made for t, with weights w_i = exp(-m * i), i = 0 for the
oldest prediction (so for m > 0 the oldest weighs most).

Kept online: a running weighted mean for each future step and how many chunks have contributed to
it, so one update costs O(K) whatever the episode length.
"""

from __future__ import annotations

import torch
from torch import Tensor


class TemporalEnsembler:
    def __init__(self, coeff: float, chunk_size: int):
        self.chunk_size = chunk_size
        self.weights = torch.exp(-coeff * torch.arange(chunk_size, dtype=torch.float64))  # (K,) w_0 = oldest
        self.cumulative_weights = torch.cumsum(self.weights, dim=0)  # (K,)
        self.reset()

    def reset(self) -> None:
        self._mean: Tensor | None = None  # (B, n, A) running mean for steps t .. t + n - 1
        self._count: Tensor | None = None  # (n,) predictions contributed to each of those steps (on the CPU)

    def update(self, chunk: Tensor) -> Tensor:
        """Add the chunk predicted at the current step (B, K, A); return the action for this step (B, A)."""
        if chunk.shape[1] != self.chunk_size:
            raise ValueError(f"chunk must hold {self.chunk_size} steps, got shape {tuple(chunk.shape)}")
        chunk64 = chunk.to(torch.float64)
        if self._mean is None:
            self._mean = chunk64.clone()
            self._count = torch.ones(self.chunk_size, dtype=torch.long)
        else:
            if self._mean.shape[0] != chunk.shape[0]:
                raise ValueError(f"batch size changed from {self._mean.shape[0]} to {chunk.shape[0]} without reset()")
            n = self._count.shape[0]  # K - 1 steps carried over
            count = self._count  # (n,)
            old = self.cumulative_weights[count - 1][None, :, None].to(
                chunk.device
            )  # (1, n, 1) weight already in the mean
            new = self.weights[count][None, :, None].to(chunk.device)  # (1, n, 1) weight of the newest prediction
            self._mean = torch.cat(
                ((self._mean * old + chunk64[:, :n] * new) / (old + new), chunk64[:, n:]), dim=1
            )  # (B, K, A)
            self._count = torch.cat((count + 1, torch.ones(self.chunk_size - n, dtype=torch.long)))
        action = self._mean[:, 0]  # (B, A)
        self._mean, self._count = self._mean[:, 1:], self._count[1:]
        return action.to(chunk.dtype)
