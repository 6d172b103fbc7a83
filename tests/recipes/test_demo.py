"""The main job's recipe, run as a subprocess with a tiny budget."""

import json
import subprocess
import sys
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[2]


def test_demo_writes_video_and_summary(tmp_path):
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "recipes.demo", "--tasks", "LiftBottle", "--episodes", "1", "--out", str(out)]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True, timeout=300)
    summary = json.loads((out / "summary.json").read_text())
    task = summary["tasks"]["LiftBottle"]
    episode = task["episodes"][0]
    assert episode["seed"] == 0 and episode["success"] is True and task["success_rate"] == 1.0
    video = cv2.VideoCapture(str(out / "LiftBottle.mp4"))
    frames = int(video.get(cv2.CAP_PROP_FRAME_COUNT))
    assert frames == episode["length"] + 1  # the reset frame and one per step
    assert not list(out.glob(".*partial*"))
