"""Fault: two runs into the same --out. Every recipe that writes a run folder holds its lock
(``vtrl.run_lock``) for the run: a second run is refused at once, naming the holder's pid and what to do; a
lock a killed run left behind does not block."""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from recipes import bc, collect, compare, pipeline, pretrain, rl, sb3_baseline
from vtrl.run_lock import FolderLocked, lock_folder, lock_path, locks_out

from .conftest import tiny_bc_inputs

ROOT = Path(__file__).resolve().parents[2]
HOLD = "import sys, time; from vtrl.run_lock import lock_folder\nwith lock_folder(sys.argv[1]):\n" \
       "    print('held', flush=True); time.sleep(120)"


def hold(folder: Path) -> subprocess.Popen:
    """A process holding the lock of ``folder``, once this returns."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


@pytest.fixture
def holder(tmp_path):
    proc = hold(tmp_path / "run")
    yield proc
    proc.kill()
    proc.wait()


RECIPES = {  # each recipe's Args, with placeholders where nothing is read before the lock is taken
    "bc": lambda out: bc.Args(variant="act-vision", task="LiftBottle", data="nowhere", out=out),
    "pretrain": lambda out: pretrain.Args(stage=1, data="nowhere", out=out),
    "rl": lambda out: rl.Args(policy="nowhere", out=out, frames=256),
    "sb3": lambda out: sb3_baseline.Args(task="LiftBottle", encoder="nowhere", out=out, frames=256),
    "collect": lambda out: collect.Args(episodes=1, out=out),
    "pipeline": lambda out: pipeline.Args(out=out),
    "compare": lambda out: compare.Args(root="nowhere", tasks=["LiftBottle"], out=out),
}
MAINS = {"bc": bc.main, "pretrain": pretrain.main, "rl": rl.main, "sb3": sb3_baseline.main, "collect": collect.main,
         "pipeline": pipeline.main, "compare": compare.main}


@pytest.mark.parametrize("recipe", sorted(RECIPES))
def test_every_recipe_refuses_a_folder_another_run_holds(tmp_path, holder, recipe):
    out = str(tmp_path / "run")
    with pytest.raises(FolderLocked, match=rf"run is in use: the process with pid {holder.pid} holds its lock .*wait "
                                           rf"for that run to finish \(or stop it: kill {holder.pid}\), or pass another "
                                           rf"--out"):
        MAINS[recipe](RECIPES[recipe](out))
    assert not (tmp_path / "run").exists()  # refused before writing anything


def test_a_killed_holder_leaves_no_lock_that_blocks(tmp_path, capsys):
    proc = hold(tmp_path / "run")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert lock_path(tmp_path / "run").read_text().strip() == str(proc.pid)  # what the kill left behind
    with lock_folder(tmp_path / "run"):
        assert lock_path(tmp_path / "run").read_text().strip() == str(os.getpid())
    assert f"taking over the lock a stopped run (pid {proc.pid}) left behind" in capsys.readouterr().out
    assert not lock_path(tmp_path / "run").exists()  # released: removed


def test_the_lock_is_exclusive_in_one_process_too(tmp_path):
    with lock_folder(tmp_path / "run"):
        with pytest.raises(FolderLocked, match="this process holds its lock"):
            with lock_folder(tmp_path / "run"):
                pass
    with lock_folder(tmp_path / "run"):  # released on exit
        pass


def test_ranks_after_the_first_share_rank_0s_lock(tmp_path, holder, monkeypatch):
    monkeypatch.setenv("RANK", "1")
    assert locks_out(lambda args: "ran")(bc.Args(variant="act-vision", task="LiftBottle", data="x",
                                                 out=str(tmp_path / "run"))) == "ran"


def test_a_folder_that_cannot_be_written_is_named(tmp_path, monkeypatch):
    def read_only(path, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(os, "open", read_only)
    with pytest.raises(OSError, match=rf"cannot write {tmp_path}/.run.lock: the file system is read-only\. Free space "
                                      rf"on that disk or make the folder writable, or pass an --out on another disk"):
        with lock_folder(tmp_path / "run"):
            pass


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in read-only folders")
def test_a_read_only_folder_is_named(tmp_path):
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(OSError, match=rf"cannot write {tmp_path}/.run.lock: permission denied"):
            with lock_folder(tmp_path / "run"):
                pass
    finally:
        tmp_path.chmod(0o755)


@pytest.mark.slow
def test_two_bc_runs_into_one_folder(tmp_path):
    """The fault as found: two ``recipes.bc`` runs into one --out. The second is refused while the first runs
    (stopped, SIGSTOP, once it holds the lock, so that it is still running whatever the machine's load), and
    the first then finishes untouched."""
    data, preset = tiny_bc_inputs(tmp_path, steps=4)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "recipes.bc", "--threads", "1", "--variant", "act-vision", "--task", "InsertHole",
           "--data", str(data), "--out", str(out), "--preset", str(preset)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    first = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (lock_path(out).exists() and lock_path(out).read_text().strip() == str(first.pid)):
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()[1][-2000:]
        time.sleep(0.05)
    first.send_signal(signal.SIGSTOP)
    try:
        second = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    finally:
        first.send_signal(signal.SIGCONT)
    assert second.returncode != 0 and f"the process with pid {first.pid} holds its lock" in second.stderr
    assert not (out / "checkpoint").exists() or "from step 0 of 4" not in second.stdout  # it did not start
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr[-2000:]
    assert "from step 0 of 4" in stdout
    logs = list((out / "logs").rglob("*.csv"))
    assert logs and all(f.read_text().count("\n") >= 1 for f in logs)
