"""The ViT: shapes, patch masking, the timm/DeiT key mapping, the last-blocks rule."""

import pytest
import torch
from safetensors.torch import save_file

from encoders import build_stage1, stage1_loss
from encoders.vit import ViT

from .conftest import make_batch, tiny_config


def _vit(image_size=16, pool="cls"):
    return ViT(image_size, 8, 32, 4, 2, 4.0, pool)


@pytest.mark.parametrize("pool", ["cls", "mean"])
def test_shapes_and_kept_patches(pool):
    vit = _vit(32, pool=pool)
    x = torch.randn(3, 3, 32, 32)
    assert vit(x).shape == (3, 32)
    keep = torch.tensor([[0, 5], [1, 2], [3, 15]])
    assert vit(x, keep).shape == (3, 32)
    assert not torch.allclose(vit(x, keep), vit(x))


def _timm_file(tmp_path, grid_side=32, prefix="module."):
    """A checkpoint in timm's layout: a ViT of another patch grid, plus a classifier head and a prefix."""
    source = _vit(grid_side)
    state = {prefix + k: v.clone() for k, v in source.state_dict().items()}
    state[prefix + "head.weight"], state[prefix + "head.bias"] = torch.randn(10, 32), torch.randn(10)
    path = tmp_path / "vit.safetensors"
    save_file(state, str(path))
    return path, source


def test_pretrained_init_maps_timm_keys_and_resizes_pos_embed(tmp_path):
    path, source = _timm_file(tmp_path)
    vit = _vit(16)
    vit.load_pretrained(path)
    for k, v in source.state_dict().items():
        if k != "pos_embed":
            assert torch.equal(vit.state_dict()[k], v), k
    assert vit.pos_embed.shape == (1, 1 + 4, 32)
    assert torch.equal(vit.pos_embed[:, 0], source.pos_embed[:, 0])


def test_pretrained_architecture_mismatch_is_explained(tmp_path):
    source = ViT(16, 8, 32, 2, 2, 4.0, "cls")
    path = tmp_path / "small.safetensors"
    save_file(source.state_dict(), str(path))
    with pytest.raises(ValueError, match=r"not fit the configured ViT \(depth 4.*missing \['blocks.2.attn.proj.bias'.*"
                                         r"Set vit_dim, vit_depth"):
        _vit(16).load_pretrained(path)
    save_file({**source.state_dict(), "dist_token": torch.zeros(1, 1, 32)}, str(path))
    with pytest.raises(ValueError, match="distilled"):
        _vit(16).load_pretrained(path)
    with pytest.raises(FileNotFoundError, match="random init"):
        _vit(16).load_pretrained(tmp_path / "absent.safetensors")


def _grads(module):
    return {n for n, p in module.named_parameters() if p.grad is not None and p.grad.abs().sum() > 0}


def test_pretrained_init_trains_only_the_last_three_blocks(tmp_path):
    path, _ = _timm_file(tmp_path, grid_side=16)
    cfg = tiny_config(pretrained_visual=str(path), pretrained_tactile=str(path))
    model = build_stage1(cfg)
    stage1_loss(model, make_batch(cfg))[0].backward()
    for encoder in (model.visual, model.tactile):
        trained = {n.split(".")[1] if n.startswith("blocks") else n.split(".")[0] for n in _grads(encoder.vit)}
        assert trained == {"1", "2", "3", "norm"}
        assert all(p.grad is not None for p in encoder.proj.parameters())
    assert not any(p.requires_grad for p in model.visual.vit.blocks[0].parameters())


def test_random_init_trains_the_whole_vit(cfg):
    model = build_stage1(cfg)
    stage1_loss(model, make_batch(cfg))[0].backward()
    assert all(p.grad is not None for p in model.visual.vit.parameters())
    assert all(p.grad is not None for p in model.tactile.vit.parameters())
