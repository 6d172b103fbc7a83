"""The encoder's checkpoints (``encoders.build``): bit-exact round trips, resuming, refusing corrupted or
mismatched checkpoints. The folder format itself: test_checkpoint_folder.py."""

import pytest
import torch

from encoders import (Stage1Model, build_stage1, fit_token_whitening, load_encoder, load_model, load_optimizer,
                      read_model, save_model, stage1_loss, stage2_from_stage1, stage2_loss, write_checkpoint)

from .conftest import assert_same_state, make_batch, tiny_config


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
    save_model(tmp_path / "ck", model, cfg, stage=1, tasks=["A"], optimizer=opt, trainer={"step": 7})
    save_model(tmp_path / "ck", model, cfg, stage=1, tasks=["A", "B"], optimizer=opt, trainer={"step": 8})  # replaces
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]
    assert sorted(p.name for p in (tmp_path / "ck").iterdir()) == [
        "config.json", "model.safetensors", "optimizer.json", "optimizer.safetensors", "trainer.json"]
    stored, ckpt = read_model(tmp_path / "ck")
    assert ckpt.kind == "vt-muse-stage1" and stored == cfg and ckpt.trainer == {"step": 8}
    assert ckpt.config["tasks"] == ["A", "B"]


def test_bit_exact_round_trip_and_resume(tmp_path, cfg):
    model, opt = _trained_stage1(cfg)
    save_model(tmp_path / "ck", model, cfg, stage=1, optimizer=opt)
    loaded, ckpt = load_model(tmp_path / "ck", cfg)
    assert_same_state(loaded.state_dict(), model.state_dict())
    opt2 = torch.optim.AdamW([p for p in loaded.parameters() if p.requires_grad], lr=1e-3)
    load_optimizer(ckpt, opt2)
    for m, o in ((model, opt), (loaded, opt2)):  # one more step each: identical
        o.zero_grad()
        stage1_loss(m, make_batch(cfg, seed=1), generator=torch.Generator().manual_seed(0))[0].backward()
        o.step()
    assert_same_state(loaded.state_dict(), model.state_dict())


def test_stage2_round_trip_and_deployable_encoder(tmp_path, cfg):
    model, _ = _trained_stage1(cfg)
    save_model(tmp_path / "s1", model, cfg, stage=1)
    stage2 = stage2_from_stage1(tmp_path / "s1")
    assert torch.equal(stage2.encoder.visual.vit.pos_embed, model.visual.vit.pos_embed)
    assert torch.equal(stage2.encoder.embed.slot, model.embed.slot)
    fit_token_whitening(stage2, [make_batch(cfg, batch_size=8, seed=s) for s in range(3)])  # saved with the weights
    assert not torch.equal(stage2.encoder.whiten_visual.matrix, torch.eye(cfg.token_dim))
    opt = torch.optim.AdamW([p for p in stage2.parameters() if p.requires_grad], lr=1e-3)
    stage2_loss(stage2, make_batch(cfg))[0].backward()
    opt.step()
    save_model(tmp_path / "s2", stage2, cfg, stage=2, optimizer=opt)
    encoder = load_encoder(tmp_path / "s2")
    assert not encoder.training and not any(p.requires_grad for p in encoder.parameters())
    assert not hasattr(encoder, "posterior")
    batch = make_batch(cfg, seed=3)
    assert torch.equal(encoder.encode(batch), stage2.eval().encoder.encode(batch))
    with pytest.raises(ValueError, match="is a Stage I checkpoint"):
        load_encoder(tmp_path / "s1")
    with pytest.raises(ValueError, match="holds a 'vt-muse-stage2' checkpoint, expected 'vt-muse-stage1'"):
        stage2_from_stage1(tmp_path / "s2")
    with pytest.raises(FileNotFoundError, match="no optimiser state: it was saved without one"):
        load_optimizer(read_model(tmp_path / "s1")[1], opt)


def test_stage1_only_ablation_deploys_stage1(tmp_path):
    cfg = tiny_config(stage1_only=True)
    save_model(tmp_path / "s1", Stage1Model(cfg), cfg, stage=1)
    encoder = load_encoder(tmp_path / "s1")
    assert encoder.encode(make_batch(cfg)).shape == (4, cfg.token_dim)


def test_corrupted_and_incomplete_checkpoints_are_refused(tmp_path, cfg):
    model, opt = _trained_stage1(cfg)
    path = save_model(tmp_path / "ck", model, cfg, stage=1, optimizer=opt)
    data = bytearray((path / "model.safetensors").read_bytes())
    data[-10] ^= 0xFF
    (path / "model.safetensors").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="model.safetensors is corrupted or truncated: sha256 expected"):
        load_model(path)
    (path / "model.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="lacks model.safetensors"):
        load_model(path)
    (path / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match="config.json is corrupted"):
        load_model(path)
    with pytest.raises(FileNotFoundError, match="absent is not a checkpoint of .*: it does not exist"):
        load_model(tmp_path / "absent")


def test_config_mismatches_are_refused(tmp_path, cfg):
    model, _ = _trained_stage1(cfg)
    path = save_model(tmp_path / "ck", model, cfg, stage=1)
    with pytest.raises(ValueError, match=r"another config than this run's.*'vit_dim': \(64, 32\).*fresh --out"):
        load_model(path, tiny_config(vit_dim=64))
    with pytest.raises(ValueError, match=r"frame encoders .* differ.*\{'token_dim': \(16, 32\)\}"):
        stage2_from_stage1(path, tiny_config(token_dim=16))
    assert stage2_from_stage1(path, tiny_config(num_masked=1, beta=0.01)).cfg.num_masked == 1
    # Weights of a 4-block ViT under a 3-block config: the weights-fit check names them.
    write_checkpoint(tmp_path / "mixed", "vt-muse-stage1", {"vt_muse": tiny_config(vit_depth=3).to_dict(),
                                                            "tasks": None}, model.state_dict())
    with pytest.raises(ValueError, match=r"do not fit the Stage1Model.*unexpected \['tactile.vit.blocks.3"):
        load_model(tmp_path / "mixed")
    write_checkpoint(tmp_path / "bogus", "vt-muse-stage1", {"vt_muse": {**cfg.to_dict(), "bogus": 1}, "tasks": None},
                     model.state_dict())
    with pytest.raises(ValueError, match="stored VT-MUSE config is invalid.*unknown keys"):
        load_model(tmp_path / "bogus")


def test_nothing_is_pickled():
    import encoders
    from pathlib import Path
    for source in Path(encoders.__file__).parent.glob("*.py"):
        text = source.read_text()
        assert "torch.save" not in text and "torch.load" not in text and "import pickle" not in text, source
