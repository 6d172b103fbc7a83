"""Save / load: a checkpoint folder (encoders.checkpoint), bit-exact, no pickle, clear errors."""

import json
from pathlib import Path

import pytest
import torch

from encoders import checkpoint
from encoders.checkpoint import write_checkpoint
from tests.policies.tiny_act import observations, tiny_config, tiny_policy, training_batch
from vtrl.policies import ACTPolicy

SOURCES = Path(__file__).resolve().parents[2] / "vtrl" / "policies"


def _trained(variant="act-vt-muse"):
    """A policy whose weights moved away from their initialisation (a few optimiser steps)."""
    policy = tiny_policy(variant)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-2)
    for _ in range(2):
        loss, _ = policy(training_batch(policy.config))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return policy.eval()


def test_round_trip_is_bit_exact(tmp_path, variant):
    policy = _trained(variant)
    folder = policy.save_pretrained(tmp_path / "act")
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "model.safetensors"]  # no temporary files
    loaded = ACTPolicy.from_pretrained(folder)
    assert not loaded.training
    assert loaded.config == policy.config
    original, restored = policy.state_dict(), loaded.state_dict()
    assert original.keys() == restored.keys()
    for name in original:
        assert original[name].dtype == restored[name].dtype and torch.equal(original[name], restored[name]), name
    assert torch.isfinite(restored["action_normalizer.std"]).all()  # stats travel with the weights
    obs = observations(policy.config, 3)
    assert torch.equal(policy.predict_chunk(obs), loaded.predict_chunk(obs))
    assert torch.equal(policy.select_action(obs), loaded.select_action(obs))


def test_files_are_json_and_safetensors_not_pickle(tmp_path):
    folder = tiny_policy().save_pretrained(tmp_path / "act")
    document = json.loads((folder / "config.json").read_text())
    assert document["kind"] == "act" and document["config"]["variant"] == "act-vt-muse"
    raw = (folder / "model.safetensors").read_bytes()
    header_length = int.from_bytes(raw[:8], "little")
    metadata = json.loads(raw[8 : 8 + header_length])["__metadata__"]
    assert raw[8:9] == b"{" and list(metadata) == ["vtrl"] and json.loads(metadata["vtrl"])["kind"] == "act"
    for path in SOURCES.glob("*.py"):
        text = path.read_text()
        assert "torch.save" not in text and "torch.load" not in text and "import pickle" not in text, path.name


def test_overwrite_replaces_both_files(tmp_path):
    first, second = tiny_policy(seed=0), tiny_policy(seed=1)
    folder = tmp_path / "act"
    first.save_pretrained(folder)
    second.save_pretrained(folder)
    loaded = ACTPolicy.from_pretrained(folder)
    assert torch.equal(
        loaded.state_dict()["network.action_out.weight"], second.state_dict()["network.action_out.weight"]
    )


def test_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere is not a checkpoint of 'act': it does not exist"):
        ACTPolicy.from_pretrained(tmp_path / "nowhere")


def test_a_run_folder_is_accepted(tmp_path, capsys):
    policy = tiny_policy()
    policy.save_pretrained(tmp_path / "run" / "checkpoint")
    loaded = ACTPolicy.from_pretrained(tmp_path / "run")
    assert "using its checkpoint" in capsys.readouterr().out
    assert torch.equal(loaded.state_dict()["network.action_out.weight"], policy.state_dict()["network.action_out.weight"])


def test_truncated_weights(tmp_path):
    folder = tiny_policy().save_pretrained(tmp_path / "act")
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:-100])
    with pytest.raises(ValueError, match="corrupted or truncated"):
        ACTPolicy.from_pretrained(folder)


def test_garbage_weights(tmp_path):
    folder = tiny_policy().save_pretrained(tmp_path / "act")
    (folder / "model.safetensors").write_bytes(b"\x80\x04not a safetensors file")
    with pytest.raises(ValueError, match="corrupted or truncated.*save again"):
        ACTPolicy.from_pretrained(folder)


def test_corrupted_config(tmp_path):
    folder = tiny_policy().save_pretrained(tmp_path / "act")
    (folder / "config.json").write_text('{"kind": "act", "config": ')
    with pytest.raises(ValueError, match="not valid JSON"):
        ACTPolicy.from_pretrained(folder)


def test_config_edited_after_save(tmp_path):
    folder = tiny_policy().save_pretrained(tmp_path / "act")
    document = json.loads((folder / "config.json").read_text())
    document["config"]["d_model"] = 64
    (folder / "config.json").write_text(json.dumps(document))
    with pytest.raises(ValueError, match=r"different saves.*'d_model': \(32, 64\)"):
        ACTPolicy.from_pretrained(folder)


def test_weights_that_do_not_fit_the_config(tmp_path):
    policy = tiny_policy()
    other = tiny_config(d_model=64)
    write_checkpoint(tmp_path / "act", "act", other.to_dict(), policy.state_dict())
    with pytest.raises(ValueError, match=r"do not fit.*\(64,\), \(32,\)"):
        ACTPolicy.from_pretrained(tmp_path / "act")


def test_expected_config_mismatch(tmp_path):
    folder = tiny_policy().save_pretrained(tmp_path / "act")
    with pytest.raises(ValueError, match=r"different config.*'variant': \('act-vision', 'act-vt-muse'\).*without"):
        ACTPolicy.from_pretrained(folder, expected_config=tiny_config("act-vision"))
    assert ACTPolicy.from_pretrained(folder, expected_config=tiny_config()).config == tiny_config()


def test_wrong_kind(tmp_path):
    write_checkpoint(tmp_path / "other", "residual", {}, {"x": torch.zeros(1)})
    with pytest.raises(ValueError, match="'residual'"):
        ACTPolicy.from_pretrained(tmp_path / "other")


def test_interrupted_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    folder = tiny_policy(seed=0).save_pretrained(tmp_path / "act")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def killed(tensors, path, metadata=None):
        with open(path, "wb") as f:
            f.write(b"half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint, "save_file", killed)
    with pytest.raises(KeyboardInterrupt):
        tiny_policy(seed=1).save_pretrained(folder)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # no partial files, old files intact
    ACTPolicy.from_pretrained(folder)
