"""Mean / standard-deviation normalisation, held as buffers (saved with the model): ``Normalizer`` applies
fixed dataset statistics, ``RunningMeanStd`` accumulates statistics batch by batch (the one running-statistics
class: dataset statistics in ``vtrl.bc``, the residual agent's inputs, PPO's return scale)."""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn


class Normalizer(nn.Module):
    """x -> (x - mean) / std and back. The buffers start as NaN so that a policy that was never given
    statistics fails loudly instead of silently training on raw values.

    ``shape``: the buffers' shape, broadcast against the trailing axes of x: ``(d,)`` for a vector
    input, ``(3, 1, 1)`` for per-channel statistics of (B, 3, H, W) images. ``set`` takes the
    statistics flat (``shape``'s element count) or in ``shape``.
    """

    def __init__(self, name: str, shape: int | tuple[int, ...], std_min: float):
        super().__init__()
        self.name = name
        self.std_min = std_min
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.register_buffer("mean", torch.full(shape, float("nan")))
        self.register_buffer("std", torch.full(shape, float("nan")))

    @property
    def is_set(self) -> bool:
        return bool(torch.isfinite(self.mean).all() and torch.isfinite(self.std).all())

    @torch.no_grad()
    def set(self, mean: Any, std: Any) -> None:
        """Copy dataset statistics in; ``std`` is bounded below by ``std_min``."""
        mean = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
        std = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
        for label, value in (("mean", mean), ("std", std)):
            if value.numel() != self.mean.numel():
                raise ValueError(
                    f"{self.name} {label} must have {self.mean.numel()} entries (shape {tuple(self.mean.shape)}), "
                    f"got shape {tuple(value.shape)}"
                )
            if not torch.isfinite(value).all():
                raise ValueError(f"{self.name} {label} has non-finite entries: {value.tolist()}")
        self.mean.copy_(mean.view_as(self.mean))
        self.std.copy_(std.view_as(self.std).clamp_min(self.std_min))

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


class RunningMeanStd(nn.Module):
    """Mean and variance (biased) per entry of ``shape`` of every sample passed to ``update``: each batch's
    moments merged into the running ones by Chan et al.'s parallel rule, in float64, stored as ``dtype``.

    ``count``: the starting sample count; 0 makes the statistics exactly those of the samples, SB3's
    ``VecNormalize`` starts at 1e-4 with mean 0 and variance 1 so that they are defined before any sample.
    """

    def __init__(self, shape: int | tuple[int, ...] = (), dtype: torch.dtype = torch.float32, count: float = 0.0):
        super().__init__()
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.register_buffer("mean", torch.zeros(shape, dtype=dtype))
        self.register_buffer("var", torch.ones(shape, dtype=dtype))
        self.register_buffer("count", torch.tensor(float(count), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        """Merge the samples ``x`` (N, *shape) (any leading dims) into the running statistics."""
        x = torch.as_tensor(x).reshape(-1, *self.mean.shape).double()  # (N, *shape)
        n, mean, var = x.shape[0], x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = mean - self.mean.double()
        m2 = self.var.double() * self.count + var * n + delta.pow(2) * self.count * n / total
        self.mean.copy_(self.mean.double() + delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)
