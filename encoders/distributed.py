"""A gradient-correct all-gather, so that every rank's samples are contrastive negatives.

Forward: concatenate every rank's (B, ...) tensor into (W * B, ...), rank order. Backward: sum the
incoming gradients over ranks (all-reduce) and return this rank's slice. Each rank's loss reads all
ranks' samples, so a sample's gradient is the sum of what every rank's loss sends it; after DDP's
gradient averaging the parameters get exactly the gradient of the mean loss on the concatenated batch.
Every rank must pass the same batch size (use ``drop_last``). Works on gloo (all_gather, all_reduce only).
"""

from __future__ import annotations

import torch
import torch.distributed as dist


def is_distributed() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


class _AllGather(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        ctx.rank, ctx.batch = dist.get_rank(), x.shape[0]
        parts = [torch.empty_like(x) for _ in range(dist.get_world_size())]
        dist.all_gather(parts, x.contiguous())
        return torch.cat(parts, dim=0)  # (W * B, ...)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        grad = grad.contiguous().clone()
        dist.all_reduce(grad, op=dist.ReduceOp.SUM)
        return grad[ctx.rank * ctx.batch:(ctx.rank + 1) * ctx.batch]  # (B, ...)


def gather_with_grad(x: torch.Tensor) -> tuple[torch.Tensor, int]:
    """(B, ...) -> (every rank's samples (W * B, ...), index of this rank's first sample in it).
    Without an initialised process group (or with one rank) returns (x, 0)."""
    if not is_distributed():
        return x, 0
    return _AllGather.apply(x), dist.get_rank() * x.shape[0]
