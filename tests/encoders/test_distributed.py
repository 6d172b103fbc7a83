"""DDP on 2 CPU processes (gloo): gathered negatives give the loss and the gradients of one process on
the concatenated batch."""

import socket

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from safetensors.torch import load_file, save_file
from torch.nn.parallel import DistributedDataParallel

from encoders import Stage1Model, random_patch_masks, stage1_loss

from .conftest import make_batch, tiny_config

WORLD, LOCAL_BATCH = 2, 3


def _setup():
    cfg = tiny_config()
    batch = make_batch(cfg, batch_size=WORLD * LOCAL_BATCH, seed=5)
    masks = random_patch_masks(cfg, WORLD * LOCAL_BATCH, torch.Generator().manual_seed(6))
    torch.manual_seed(0)
    return cfg, Stage1Model(cfg), batch, masks


def _worker(rank, port, out):
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=WORLD)
    try:
        cfg, model, batch, masks = _setup()
        part = slice(rank * LOCAL_BATCH, (rank + 1) * LOCAL_BATCH)
        ddp = DistributedDataParallel(model)
        loss, _ = stage1_loss(ddp, {k: v[part] for k, v in batch.items()}, gather=True,
                              masks=(masks[0][part], masks[1][part]))
        loss.backward()  # DDP averages the gradients over ranks
        mean_loss = loss.detach().clone()
        dist.all_reduce(mean_loss)
        if rank == 0:
            grads = {n: p.grad for n, p in model.named_parameters()}
            save_file({**grads, "__loss__": mean_loss / WORLD}, out)
    finally:
        dist.destroy_process_group()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_gathered_ddp_loss_and_gradients_equal_the_single_process_ones(tmp_path):
    out = str(tmp_path / "rank0.safetensors")
    mp.spawn(_worker, args=(_free_port(), out), nprocs=WORLD, join=True)
    cfg, model, batch, masks = _setup()
    loss, _ = stage1_loss(model, batch, masks=masks)
    loss.backward()
    ddp = load_file(out)
    assert torch.allclose(ddp.pop("__loss__"), loss.detach(), rtol=1e-5, atol=1e-6)
    for name, p in model.named_parameters():
        assert torch.allclose(ddp[name], p.grad, rtol=1e-4, atol=1e-6), name


def test_local_negatives_differ_from_gathered_ones():
    """Guards the test above: without gathering, each rank's loss sees only its own negatives."""
    cfg, model, batch, masks = _setup()
    full, _ = stage1_loss(model, batch, masks=masks)
    halves = [stage1_loss(model, {k: v[i * LOCAL_BATCH:(i + 1) * LOCAL_BATCH] for k, v in batch.items()},
                          masks=(masks[0][i * LOCAL_BATCH:(i + 1) * LOCAL_BATCH],
                                 masks[1][i * LOCAL_BATCH:(i + 1) * LOCAL_BATCH]))[0] for i in range(WORLD)]
    assert not torch.allclose(sum(halves) / WORLD, full)
