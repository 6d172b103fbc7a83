"""Run a recipe as a subprocess and kill it (SIGKILL) once its checkpoint has passed a number of frames (or steps)."""

import json
import signal
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def kill_after(command: list[str], out: Path, frames: int, timeout: float = 200, counter: str = "frames") -> dict:
    """Start ``command`` in the repository root, kill it once ``<out>/checkpoint/trainer.json`` counts at least
    ``frames`` (its ``counter`` key: "step" for BC and pretraining); returns that trainer state as the kill left it."""
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    state = out / "checkpoint" / "trainer.json"
    deadline = time.monotonic() + timeout
    try:
        while not (state.exists() and json.loads(state.read_text())[counter] >= frames):
            assert proc.poll() is None and time.monotonic() < deadline, "the run ended or stalled before the kill"
            time.sleep(0.1)
    finally:  # killed on a failure too: a stalled run must not outlive the test
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    return json.loads(state.read_text())
