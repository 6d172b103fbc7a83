"""Data-parallel training under ``torchrun`` (one process per GPU or CPU core), or a single process."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class World:
    rank: int
    size: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_world(device: torch.device) -> World:
    """Join the process group ``torchrun`` describes (gloo on CPU, NCCL on GPUs: one per process); else a
    world of one on ``device``."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size == 1:
        return World(0, 1, device)
    rank = int(os.environ["RANK"])
    if device.type == "cuda":
        local = int(os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(local)
        dist.init_process_group("nccl")
        return World(rank, size, torch.device("cuda", local))
    dist.init_process_group("gloo")
    return World(rank, size, torch.device("cpu"))


def close_world(world: World) -> None:
    """Leave the process group once every rank is here. Release DDP wrappers first: a gloo group
    destroyed at interpreter exit, after a peer has left, hangs in its destructor."""
    if world.size > 1 and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()
