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


def _all_tokens_forward(vit: ViT, x: torch.Tensor) -> torch.Tensor:
    """The ViT as written in the paper's terms: every block on every token, then the pooling (the reference)."""
    tokens = vit.patch_embed(x) + vit.pos_embed[:, 1:]
    tokens = torch.cat([(vit.cls_token + vit.pos_embed[:, :1]).expand(x.shape[0], -1, -1), tokens], dim=1)
    for block in vit.blocks:
        tokens = tokens + block.attn(block.norm1(tokens))  # attention with every token as a query
        tokens = tokens + block.mlp(block.norm2(tokens))
    tokens = vit.norm(tokens)
    return tokens[:, 0] if vit.pool == "cls" else tokens[:, 1:].mean(dim=1)


@pytest.mark.parametrize("pool", ["cls", "mean"])
def test_the_last_block_computes_only_what_the_pooling_reads(pool):
    """With class-token pooling the last block runs the class token alone as a query (its patches' outputs are
    never read): the token equals the all-tokens computation, and so do its gradients (in float64, to 1e-10: the
    same math; in float32 the kernels round differently for one query row)."""
    torch.manual_seed(0)
    vit, x = _vit(32, pool=pool), torch.randn(3, 3, 32, 32)
    torch.testing.assert_close(vit(x), _all_tokens_forward(vit, x), rtol=1e-5, atol=1e-6)
    vit, x = vit.double(), x.double()
    torch.testing.assert_close(vit(x), _all_tokens_forward(vit, x), rtol=1e-10, atol=1e-12)
    grads = [torch.autograd.grad(f(vit, x).square().sum(), list(vit.parameters()))
             for f in (ViT.__call__, _all_tokens_forward)]
    for fast, reference in zip(*grads):
        torch.testing.assert_close(fast, reference, rtol=1e-10, atol=1e-12)


def test_a_vit_without_blocks_is_refused():
    with pytest.raises(ValueError, match="at least 1 block"):
        ViT(16, 8, 32, 0, 2, 4.0, "cls")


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
