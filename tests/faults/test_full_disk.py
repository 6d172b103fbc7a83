"""Fault: a full disk or a read-only folder under a run. The write fails with an error that names the path, the
cause and the fix, and leaves nothing half-written: no ``.<name>.partial-<pid>`` beside a file, no
``.<name>.tmp-<pid>/`` beside a checkpoint, the previous checkpoint whole."""

import errno
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import encoders.checkpoint
import vtrl.data.episode_file
from encoders import read_checkpoint, write_checkpoint
from encoders.atomic import write_atomic
from encoders.presets import load_preset
from recipes import bc
from vtrl.data import write_episode
from vtrl.run_lock import lock_path

from ..data.conftest import make_steps
from .conftest import tiny_bc_inputs

ROOT = Path(__file__).resolve().parents[2]
FIX = r"Free space on that disk or make the folder writable, or pass an --out on another disk; then rerun"


def full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*") if ".partial-" in p.name or ".tmp-" in p.name)


def test_a_checkpoint_past_the_file_size_limit_keeps_the_old_one(tmp_path):
    """A real write error from the OS (the file size limit, as a full disk would fail it): safetensors reports it
    as its own error, turned into the OSError it is."""
    folder = write_checkpoint(tmp_path / "checkpoint", "test", {"n": 1}, {"w": torch.arange(4.0)})
    script = ("import resource, signal, sys, torch\nfrom encoders import write_checkpoint\n"
              "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
              "resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 16, 1 << 16))\n"
              "write_checkpoint(sys.argv[1], 'test', {'n': 2}, {'w': torch.zeros(1 << 20)})\n")
    result = subprocess.run([sys.executable, "-c", script, str(folder)], cwd=ROOT, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode != 0
    last = result.stderr.strip().splitlines()[-1]
    assert f"cannot write {folder}" in last and "the file size limit (ulimit -f) is exceeded" in last, last
    assert leftovers(tmp_path) == []
    ckpt = read_checkpoint(folder, "test")
    assert ckpt.config == {"n": 1} and torch.equal(ckpt.tensors["w"], torch.arange(4.0))


def test_a_full_disk_during_bc_names_the_checkpoint(tmp_path, monkeypatch):
    data, preset = tiny_bc_inputs(tmp_path, steps=2)
    out = tmp_path / "run"
    monkeypatch.setattr(encoders.checkpoint, "save_file", full_disk)
    with pytest.raises(OSError, match=rf"cannot write {out}/checkpoint: no space left on the disk\. {FIX}"):
        bc.main(load_preset(bc.Args, str(preset), variant="act-vision", task="InsertHole", data=str(data),
                            out=str(out)))
    assert leftovers(tmp_path) == [] and not (out / "checkpoint").exists()
    assert not lock_path(out).exists()  # the lock went with the run


def test_a_full_disk_in_collection_staging(tmp_path, monkeypatch):
    monkeypatch.setattr(vtrl.data.episode_file.np, "savez", full_disk)
    target = tmp_path / "staging" / "InsertHole" / "0000003.npz"
    with pytest.raises(OSError, match=rf"cannot write {target} \([^)]*\): no space left on the disk|cannot write "
                                      rf"{target}: no space left on the disk"):
        write_episode(target, make_steps(4, seed=0), "InsertHole", 3)
    assert leftovers(tmp_path) == [] and not target.exists()
    monkeypatch.undo()
    write_episode(target, make_steps(4, seed=0), "InsertHole", 3)  # space again: the same call succeeds
    assert target.is_file()


def test_a_read_only_file_system_keeps_the_old_file(tmp_path, monkeypatch):
    target = write_atomic(tmp_path / "run.json", "old")

    def read_only(src, dst):
        raise OSError(errno.EROFS, "Read-only file system", str(dst))

    monkeypatch.setattr(os, "replace", read_only)
    with pytest.raises(OSError, match=rf"cannot write {target}: the file system is read-only\. {FIX}"):
        write_atomic(target, "new")
    assert target.read_text() == "old" and leftovers(tmp_path) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in read-only folders")
def test_a_read_only_folder(tmp_path):
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o555)
    try:
        with pytest.raises(OSError, match=rf"cannot write {tmp_path}/ro/run.json .*: permission denied\. {FIX}"):
            write_atomic(tmp_path / "ro" / "run.json", "x")
        with pytest.raises(OSError, match=rf"cannot write {tmp_path}/ro/checkpoint .*: permission denied\. {FIX}"):
            write_checkpoint(tmp_path / "ro" / "checkpoint", "test", {}, {"w": torch.zeros(1)})
    finally:
        (tmp_path / "ro").chmod(0o755)
    assert leftovers(tmp_path) == []
