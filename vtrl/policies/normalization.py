"""Mean / standard-deviation normalisation from dataset statistics, held as buffers (saved with the model)."""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn


class Normalizer(nn.Module):
    """x -> (x - mean) / std and back. The buffers start as NaN so that a policy that was never given
    statistics fails loudly instead of silently training on raw values."""

    def __init__(self, name: str, dim: int, std_min: float):
        super().__init__()
        self.name = name
        self.std_min = std_min
        self.register_buffer("mean", torch.full((dim,), float("nan")))
        self.register_buffer("std", torch.full((dim,), float("nan")))

    @property
    def is_set(self) -> bool:
        return bool(torch.isfinite(self.mean).all() and torch.isfinite(self.std).all())

    @torch.no_grad()
    def set(self, mean: Any, std: Any) -> None:
        """Copy dataset statistics in; ``std`` is bounded below by ``std_min``."""
        mean = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
        std = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
        for label, value in (("mean", mean), ("std", std)):
            if value.shape != self.mean.shape:
                raise ValueError(
                    f"{self.name} {label} must have shape {tuple(self.mean.shape)}, got {tuple(value.shape)}"
                )
            if not torch.isfinite(value).all():
                raise ValueError(f"{self.name} {label} has non-finite entries: {value.tolist()}")
        self.mean.copy_(mean)
        self.std.copy_(std.clamp_min(self.std_min))

    def _check(self) -> None:
        if not self.is_set:
            raise RuntimeError(
                f"the {self.name} normalisation statistics are not set: pass the dataset's statistics as "
                f"ACTPolicy(config, stats={{'{self.name}': {{'mean': ..., 'std': ...}}, ...}}) "
                "or load a saved policy with ACTPolicy.from_pretrained"
            )

    def normalize(self, x: Tensor) -> Tensor:
        self._check()
        return (x - self.mean) / self.std

    def unnormalize(self, x: Tensor) -> Tensor:
        self._check()
        return x * self.std + self.mean
