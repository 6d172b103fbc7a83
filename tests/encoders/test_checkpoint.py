"""Checkpoint folders: bit-exact round trips, resuming, refusing corrupted or mismatched checkpoints."""

import json

import pytest
import torch

from encoders import (Stage1Model, build_stage1, load_encoder, load_model, load_optimizer, read_checkpoint,
                      save_checkpoint, stage1_loss, stage2_from_stage1, stage2_loss)

from .conftest import make_batch, tiny_config


def _trained_stage1(cfg, steps=1):
    model = build_stage1(cfg)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    for _ in range(steps):
        opt.zero_grad()
        stage1_loss(model, make_batch(cfg), generator=torch.Generator().manual_seed(0))[0].backward()
        opt.step()
    return model, opt


def test_folder_layout_and_no_leftovers(tmp_path, cfg):
    model, opt = _trained_stage1(cfg)
    save_checkpoint(tmp_path / "ck", model, cfg, stage=1, optimizer=opt, extra={"step": 7})
    save_checkpoint(tmp_path / "ck", model, cfg, stage=1, optimizer=opt, extra={"step": 8})  # replaces
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == [
        "config.json", "model.safetensors", "optimizer.json", "optimizer.safetensors"]
    ckpt = read_checkpoint(tmp_path / "ck")
    assert ckpt.stage == 1 and ckpt.config == cfg and ckpt.extra == {"step": 8}


def test_bit_exact_round_trip_and_resume(tmp_path, cfg):
    model, opt = _trained_stage1(cfg)
    save_checkpoint(tmp_path / "ck", model, cfg, stage=1, optimizer=opt)
    loaded, _ = load_model(tmp_path / "ck", cfg)
    for (k, a), (_, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), k
    opt2 = torch.optim.AdamW([p for p in loaded.parameters() if p.requires_grad], lr=1e-3)
    load_optimizer(tmp_path / "ck", opt2)
    for m, o in ((model, opt), (loaded, opt2)):  # one more step each: identical
        o.zero_grad()
        stage1_loss(m, make_batch(cfg, seed=1), generator=torch.Generator().manual_seed(0))[0].backward()
        o.step()
    for (k, a), (_, b) in zip(model.state_dict().items(), loaded.state_dict().items()):
        assert torch.equal(a, b), k


def test_stage2_round_trip_and_deployable_encoder(tmp_path, cfg):
    model, _ = _trained_stage1(cfg)
    save_checkpoint(tmp_path / "s1", model, cfg, stage=1)
    stage2 = stage2_from_stage1(tmp_path / "s1")
    assert torch.equal(stage2.encoder.visual.vit.pos_embed, model.visual.vit.pos_embed)
    assert torch.equal(stage2.encoder.embed.slot, model.embed.slot)
    opt = torch.optim.AdamW([p for p in stage2.parameters() if p.requires_grad], lr=1e-3)
    stage2_loss(stage2, make_batch(cfg))[0].backward()
    opt.step()
    save_checkpoint(tmp_path / "s2", stage2, cfg, stage=2, optimizer=opt)
    encoder = load_encoder(tmp_path / "s2")
    assert not encoder.training and not any(p.requires_grad for p in encoder.parameters())
    assert not hasattr(encoder, "posterior")
    batch = make_batch(cfg, seed=3)
    assert torch.equal(encoder.encode(batch), stage2.eval().encoder.encode(batch))
    with pytest.raises(ValueError, match="is a Stage I checkpoint"):
        load_encoder(tmp_path / "s1")
    with pytest.raises(ValueError, match="is a Stage 2 checkpoint, expected Stage 1"):
        stage2_from_stage1(tmp_path / "s2")


def test_stage1_only_ablation_deploys_stage1(tmp_path):
    cfg = tiny_config(stage1_only=True)
    save_checkpoint(tmp_path / "s1", Stage1Model(cfg), cfg, stage=1)
    encoder = load_encoder(tmp_path / "s1")
    assert encoder.encode(make_batch(cfg)).shape == (4, cfg.token_dim)


def test_corrupted_and_incomplete_checkpoints_are_refused(tmp_path, cfg):
    model, opt = _trained_stage1(cfg)
    path = save_checkpoint(tmp_path / "ck", model, cfg, stage=1, optimizer=opt)
    data = bytearray((path / "model.safetensors").read_bytes())
    data[-10] ^= 0xFF
    (path / "model.safetensors").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="model.safetensors is corrupted: sha256 expected"):
        load_model(path)
    (path / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="lacks model.safetensors"):
        load_model(path)
    (path / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="config.json is corrupted"):
        load_model(path)
    with pytest.raises(FileNotFoundError, match="no checkpoint folder"):
        load_model(tmp_path / "absent")


def test_config_mismatches_are_refused(tmp_path, cfg):
    model, _ = _trained_stage1(cfg)
    path = save_checkpoint(tmp_path / "ck", model, cfg, stage=1)
    with pytest.raises(ValueError, match="vit_dim: checkpoint 32, run 64"):
        load_model(path, tiny_config(vit_dim=64))
    with pytest.raises(ValueError, match="token_dim: checkpoint 32, run 16"):
        stage2_from_stage1(path, tiny_config(token_dim=16))
    assert stage2_from_stage1(path, tiny_config(num_masked=1, beta=0.01)).cfg.num_masked == 1
    meta = json.loads((path / "config.json").read_text())
    meta["config"]["vit_depth"] = 3  # weights of a 4-block ViT under a 3-block config
    (path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"unexpected keys \['tactile.vit.blocks.3"):
        load_model(path)
    meta["config"]["bogus"] = 1
    (path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="unknown keys"):
        load_model(path)


def test_nothing_is_pickled():
    import encoders
    from pathlib import Path
    for source in Path(encoders.__file__).parent.glob("*.py"):
        text = source.read_text()
        assert "torch.save" not in text and "torch.load" not in text and "import pickle" not in text, source
