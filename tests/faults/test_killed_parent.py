"""Fault: a run killed with SIGKILL while its workers compute. Collection's, evaluation's and the RL envs'
worker processes must die with it (``vtrl.worker_process``), not finish their task beside the resumed run."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

POOL = """
import time
from vtrl.worker_process import worker_pool
with worker_pool(2) as pool:
    futures = [pool.submit(time.sleep, 120) for _ in range(2)]  # a task that outlasts the test
    time.sleep(1)
    print("ready", flush=True)
    time.sleep(120)
"""

RL_ENVS = """
import time
from vtrl.rl.env import make_rl_env
env = make_rl_env("LiftBottle", None, num_envs=2, env_kwargs={"image_size": 16, "tactile_shape": (8, 8)})
env.reset()
print("ready", flush=True)
time.sleep(120)
"""


def descendants(pid: int) -> set[int]:
    """The live (not zombie) processes below ``pid``, from /proc."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            state, ppid = stat.rsplit(")", 1)[1].split()[:2]
            if state != "Z":
                parents[int(entry.name)] = int(ppid)
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pids: set[int]) -> set[int]:
    live = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            live.add(pid)
    return live


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("script", [POOL, RL_ENVS], ids=["worker_pool", "rl_env_workers"])
def test_workers_die_with_a_killed_parent(script):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    parent = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    workers = set()
    try:
        assert parent.stdout.readline().strip() == "ready"
        workers = descendants(parent.pid)
        assert len(workers) >= 2  # the two workers (and multiprocessing's resource tracker)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 10
        while alive(workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not alive(workers), f"workers {sorted(alive(workers))} outlived their killed parent"
    finally:
        parent.kill()
        for pid in alive(workers):
            os.kill(pid, signal.SIGKILL)
