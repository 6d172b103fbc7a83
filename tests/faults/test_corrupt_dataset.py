"""Fault: one flipped byte in a dataset's ``action.memmap``. The quick check (sizes, shapes, the episode table)
cannot see it; the recipes that train verify every file's hash first, and refuse before training."""

import pytest

from recipes import bc, pretrain
from vtrl.data import DatasetError, build_dataset, open_dataset, write_episode

from ..data.conftest import make_steps


@pytest.fixture
def corrupted(tmp_path):
    files = [write_episode(tmp_path / f"e{i}.npz", make_steps(6, seed=i), "InsertHole", i) for i in range(3)]
    data = build_dataset(files, tmp_path / "data", ["InsertHole"], bc_per_task=2, heldout_per_task=0)
    memmap = data / "td" / "action.memmap"
    raw = bytearray(memmap.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    memmap.write_bytes(bytes(raw))
    open_dataset(data)  # what the recipes used to check: it passes
    return data


MESSAGE = (r"action.memmap does not match its checksum in meta.json \(sha256 expected [0-9a-f]{16}\.\.\., found "
           r"[0-9a-f]{16}\.\.\.\): the data is corrupted; restore the dataset from a copy, or collect it again")


def test_bc_refuses_a_corrupted_dataset(corrupted, tmp_path):
    with pytest.raises(DatasetError, match=MESSAGE):
        bc.main(bc.Args(variant="act-vision", task="InsertHole", data=str(corrupted), out=str(tmp_path / "bc")))
    assert not (tmp_path / "bc" / "checkpoint").exists()


def test_pretraining_refuses_a_corrupted_dataset(corrupted, tmp_path):
    with pytest.raises(DatasetError, match=MESSAGE):
        pretrain.main(pretrain.Args(stage=1, data=str(corrupted), out=str(tmp_path / "enc")))
    assert not (tmp_path / "enc" / "checkpoint").exists()
