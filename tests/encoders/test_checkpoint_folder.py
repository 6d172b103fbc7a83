"""The checkpoint folder (``encoders.checkpoint``) and the atomic writers (``encoders.atomic``): bit-exact round
trips, refusal of tampered, mixed, missing and old-format files, crashes mid-publish, and run folders."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from encoders import checkpoint
from encoders.atomic import publish_folder, unfinished, write_atomic
from encoders.checkpoint import (check_same_config, check_weights_fit, find_checkpoint, load_optimizer, read_checkpoint,
                                 write_checkpoint)

ROOT = Path(__file__).resolve().parents[2]
CONFIG = {"width": 3, "sizes": [1, 2], "name": "tiny"}


def tensors(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"w": torch.randn(3, 4, generator=g), "half": torch.randn(5, generator=g).half(),
            "bf16": torch.randn(2, generator=g).bfloat16(), "steps": torch.arange(4),
            "mask": torch.rand(3, generator=g) > 0.5,
            "view": torch.randn(6, generator=g)[::2]}  # a strided view is stored contiguously


def trained_optimizer() -> torch.optim.Optimizer:
    param = torch.nn.Parameter(torch.randn(3, 2))
    optimizer = torch.optim.AdamW([param], lr=1e-2)
    param.sum().backward()
    optimizer.step()
    return optimizer


def test_round_trip_is_bit_exact(tmp_path):
    saved, optimizer = tensors(), trained_optimizer()
    folder = write_checkpoint(tmp_path / "ck", "thing", CONFIG, saved, optimizer=optimizer, trainer={"step": 3},
                              beside=[lambda tmp: (tmp / "run.json").write_text("{}")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]  # nothing left beside it
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "model.safetensors", "optimizer.json",
                                                        "optimizer.safetensors", "run.json", "trainer.json"]
    ckpt = read_checkpoint(folder, "thing")
    assert ckpt.path == folder and ckpt.kind == "thing" and ckpt.config == CONFIG and ckpt.trainer == {"step": 3}
    assert set(ckpt.files) == {"model.safetensors", "optimizer.json", "optimizer.safetensors", "run.json",
                               "trainer.json"}
    assert ckpt.tensors.keys() == saved.keys()
    for name, tensor in saved.items():
        assert ckpt.tensors[name].dtype == tensor.dtype and torch.equal(ckpt.tensors[name], tensor), name
    restored = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(3, 2))], lr=1.0)
    load_optimizer(ckpt, restored)
    before, after = optimizer.state_dict(), restored.state_dict()
    assert json.loads(json.dumps(before["param_groups"])) == after["param_groups"]  # betas: a tuple, then a list
    for key, value in before["state"][0].items():
        assert torch.equal(torch.as_tensor(after["state"][0][key]), torch.as_tensor(value)), key
    bare = read_checkpoint(write_checkpoint(tmp_path / "bare", "thing", CONFIG, saved), ("other", "thing"))
    assert bare.trainer is None and bare.files == ("model.safetensors",)
    with pytest.raises(FileNotFoundError, match="no optimiser state"):
        load_optimizer(bare, restored)


def test_optimizer_states_that_do_not_fit_are_refused(tmp_path):
    ckpt = read_checkpoint(write_checkpoint(tmp_path / "ck", "thing", CONFIG, tensors(), optimizer=trained_optimizer()),
                           "thing")
    two = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(3, 2)), torch.nn.Parameter(torch.zeros(1))])
    with pytest.raises(ValueError, match="does not fit this optimiser.*same trainable parameters, in the same order"):
        load_optimizer(ckpt, two)

    class Odd(torch.optim.SGD):  # a non-tensor state JSON cannot hold
        def state_dict(self):
            state = super().state_dict()
            state["state"] = {0: {"schedule": object()}}
            return state

    with pytest.raises(TypeError, match="JSON cannot store.*Adam, AdamW, SGD"):
        odd = Odd([torch.nn.Parameter(torch.zeros(1))])
        write_checkpoint(tmp_path / "odd", "thing", CONFIG, tensors(), optimizer=odd)
    assert not (tmp_path / "odd").exists() and not unfinished(tmp_path / "odd")


@pytest.mark.parametrize("damage", ["flipped byte", "truncated"])
@pytest.mark.parametrize("name", ["model.safetensors", "trainer.json", "optimizer.safetensors", "optimizer.json",
                                  "run.json"])
def test_a_tampered_file_is_named(tmp_path, name, damage):
    folder = write_checkpoint(tmp_path / "ck", "thing", CONFIG, tensors(), optimizer=trained_optimizer(),
                              trainer={"step": 3}, beside=[lambda tmp: (tmp / "run.json").write_text("{}")])
    data = bytearray((folder / name).read_bytes())
    if damage == "truncated":
        del data[len(data) // 2:]
    else:
        data[len(data) // 2] ^= 0xFF
    (folder / name).write_bytes(bytes(data))
    with pytest.raises(ValueError, match=rf"{name} is corrupted or truncated: sha256 expected .*save again"):
        read_checkpoint(folder, "thing")


def test_missing_and_mixed_files_are_refused(tmp_path):
    first = write_checkpoint(tmp_path / "a", "thing", CONFIG, tensors(0), trainer={"step": 1})
    second = write_checkpoint(tmp_path / "b", "thing", {**CONFIG, "width": 4}, tensors(1))
    (first / "trainer.json").unlink()
    with pytest.raises(FileNotFoundError, match="lacks trainer.json, listed in config.json.*incomplete"):
        read_checkpoint(first, "thing")
    (first / "model.safetensors").write_bytes((second / "model.safetensors").read_bytes())  # weights of another save
    with pytest.raises(ValueError, match="model.safetensors is corrupted or truncated"):
        read_checkpoint(first, "thing")
    document = json.loads((second / "config.json").read_text())
    document["config"]["width"] = 5  # config.json edited after the save: the weights' header disagrees
    (second / "config.json").write_text(json.dumps(document))
    with pytest.raises(ValueError, match=r"different saves.*\{'width': \(4, 5\)\}. Restore the matching config.json"):
        read_checkpoint(second, "thing")


def test_wrong_kind_and_corrupted_config(tmp_path):
    folder = write_checkpoint(tmp_path / "ck", "thing", CONFIG, tensors())
    with pytest.raises(ValueError, match="holds a 'thing' checkpoint, expected 'act' or 'residual'"):
        read_checkpoint(folder, ("act", "residual"))
    (folder / "config.json").write_text('{"kind": "thing", ')
    with pytest.raises(ValueError, match="config.json is corrupted \\(not valid JSON"):
        read_checkpoint(folder, "thing")


@pytest.mark.parametrize("document", [
    {"kind": "act", "format_version": 1, "config": {}},  # the policy folders before issue 12
    {"format": "vtmuse-checkpoint", "version": 1, "stage": 2, "config": {}, "files": {}, "extra": {}},  # the encoder's
    {"format": "vtrl-checkpoint", "format_version": 2, "kind": "act", "config": {}, "files": {}},  # header in 3 keys
])
def test_an_old_format_folder_says_what_to_do(tmp_path, document):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "config.json").write_text(json.dumps(document))
    with pytest.raises(ValueError, match=r"expected a checkpoint of format 'vtrl-checkpoint' version 3, found .*"
                                         r"rerun the recipe that wrote it"):
        read_checkpoint(tmp_path / "old", ("act", "vt-muse-stage2"))


def test_a_crash_mid_publish_leaves_the_old_checkpoint(tmp_path, monkeypatch):
    folder = write_checkpoint(tmp_path / "ck", "thing", CONFIG, tensors(0), trainer={"step": 1})
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def killed(tensors, path, metadata=None):
        Path(path).write_bytes(b"half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint, "save_file", killed)
    with pytest.raises(KeyboardInterrupt):
        write_checkpoint(folder, "thing", CONFIG, tensors(1), trainer={"step": 2})
    with pytest.raises(KeyboardInterrupt):
        write_checkpoint(tmp_path / "new", "thing", CONFIG, tensors(1))
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # the old checkpoint, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]  # no partial folder, nothing under "new"
    assert read_checkpoint(folder, "thing").trainer == {"step": 1}


def test_a_failing_writer_beside_aborts_the_publish(tmp_path):
    folder = write_checkpoint(tmp_path / "ck", "thing", CONFIG, tensors(0))

    def failing(tmp):
        (tmp / "run.json").write_text("{")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_checkpoint(folder, "thing", CONFIG, tensors(1), beside=[failing])
    assert not (folder / "run.json").exists() and not unfinished(folder)
    assert torch.equal(read_checkpoint(folder, "thing").tensors["w"], tensors(0)["w"])


def test_publish_folder_replaces_or_keeps(tmp_path):
    with publish_folder(tmp_path / "out") as tmp:
        (tmp / "a").write_text("first")
    with pytest.raises(RuntimeError, match="killed"):
        with publish_folder(tmp_path / "out") as tmp:
            (tmp / "a").write_text("second")
            raise RuntimeError("killed")
    assert (tmp_path / "out" / "a").read_text() == "first" and not unfinished(tmp_path / "out")
    with publish_folder(tmp_path / "out") as tmp:
        (tmp / "b").write_text("third")
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["b"]


def test_write_atomic(tmp_path):
    path = write_atomic(tmp_path / "sub" / "a.json", '{"x": 1}')
    assert path.read_text() == '{"x": 1}' and write_atomic(path, b"\x00\x01").read_bytes() == b"\x00\x01"
    seen = []

    def failing(tmp):
        tmp.write_text("partial")
        seen.append((tmp, sorted(path.parent.glob("*.json"))))  # what a kill here would leave: unseen by globs
        raise ValueError("writer failed")

    with pytest.raises(ValueError, match="writer failed"):
        write_atomic(path, failing)
    tmp, globbed = seen[0]
    assert tmp.name == "a.json" and tmp.parent.parent == path.parent and globbed == [path]  # its name, hidden
    assert path.read_bytes() == b"\x00\x01" and sorted(p.name for p in path.parent.iterdir()) == ["a.json"]
    write_atomic(path, lambda tmp: tmp.write_text("by a writer"))
    assert path.read_text() == "by a writer"


def test_run_folders_are_accepted_wherever_their_checkpoint_is(tmp_path, capsys):
    run = tmp_path / "run"
    write_checkpoint(run / "checkpoint", "agent", CONFIG, tensors(0))
    assert find_checkpoint(run / "checkpoint", "agent") == run / "checkpoint"  # a checkpoint: itself, silently
    assert capsys.readouterr().out == ""
    assert read_checkpoint(run, "agent").path == run / "checkpoint"
    assert f"{run} is a run folder: using its checkpoint {run / 'checkpoint'} (agent)" in capsys.readouterr().out
    with pytest.raises(FileNotFoundError, match=r"not a checkpoint of 'policy': checkpoint/ holding a 'agent' "
                                                r"checkpoint\. Expected a checkpoint folder.*pass one of those"):
        find_checkpoint(run, "policy")
    write_checkpoint(run / "policy", "policy", CONFIG, tensors(1))  # an RL run: policy/ beside checkpoint/
    assert find_checkpoint(run, "policy") == run / "policy" and find_checkpoint(run, "agent") == run / "checkpoint"
    (tmp_path / "logs").mkdir()
    with pytest.raises(FileNotFoundError, match="it holds neither config.json nor policy/ or checkpoint/"):
        read_checkpoint(tmp_path / "logs", "agent")
    with pytest.raises(FileNotFoundError, match="it does not exist"):
        read_checkpoint(tmp_path / "nowhere", "agent")


def test_the_two_checks_name_what_differs():
    with pytest.raises(ValueError, match=r"^src; fields that differ \{field: \(expected, found\)\}: "
                                         r"\{'a': \(1, 2\), 'c': \('<missing>', 3\)\}\. fix it$"):
        check_same_config({"a": 1, "b": (1, 2)}, {"a": 2, "b": [1, 2], "c": 3}, "src", "fix it")
    check_same_config({"a": 1, "b": 5}, {"a": 1, "b": 6}, "src", "fix", fields=["a"])
    own = {f"p{i}": torch.zeros(2) for i in range(7)}
    found = {"p0": torch.zeros(3), "extra": torch.zeros(1)}
    with pytest.raises(ValueError, match=r"src: the weights do not fit the net; missing \['p1', 'p2', 'p3', 'p4', "
                                         r"'p5'\] and 1 more, unexpected \['extra'\], shapes \(expected, found\) "
                                         r"\{'p0': \(\(2,\), \(3,\)\)\}"):
        check_weights_fit(own, found, "src", "the net")


def test_the_writer_loads_no_torch():
    code = "import sys, encoders.atomic, vtrl.data.episode_file; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


SAVE_IN_A_PROCESS = """
import sys, torch
from encoders.checkpoint import write_checkpoint
torch.manual_seed(0)
write_checkpoint(sys.argv[1], "act", {"b": 1, "a": [2, 3]}, {"w": torch.randn(3, 2), "b": torch.zeros(2)})
"""


def test_the_same_save_in_two_processes_gives_the_same_bytes(tmp_path):
    """A checkpoint is a function of what is saved: processes (each with its own hash seed) write identical
    files, so their sha256 agree and runs can be compared by them."""
    saves = [tmp_path / str(seed) for seed in range(4)]  # safetensors' map order is random: 4 saves, not 2
    for folder in saves:
        subprocess.run([sys.executable, "-c", SAVE_IN_A_PROCESS, str(folder)], check=True,
                       env={**os.environ, "PYTHONHASHSEED": folder.name}, timeout=120)
    for file in ("config.json", "model.safetensors"):
        assert len({(folder / file).read_bytes() for folder in saves}) == 1, file
