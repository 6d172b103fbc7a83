"""The main job's recipe, run as a subprocess with a tiny budget."""

import json
import subprocess
import sys
from pathlib import Path

import av
import cv2

ROOT = Path(__file__).resolve().parents[2]


def test_demo_writes_video_and_summary(tmp_path):
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "recipes.demo", "--tasks", "LiftBottle", "--episodes", "1", "--out", str(out), "--grids"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True, timeout=300)
    summary = json.loads((out / "summary.json").read_text())
    task = summary["tasks"]["LiftBottle"]
    episode = task["episodes"][0]
    assert episode["seed"] == 0 and episode["success"] is True and task["success_rate"] == 1.0
    with av.open(str(out / "LiftBottle.mp4")) as video:
        assert video.streams.video[0].codec_context.name == "h264"
        frames = sum(1 for _ in video.decode(video=0))
    assert frames == episode["length"] + 1  # the reset frame and one per step
    assert not list(out.glob(".*partial*"))
    grid = cv2.imread(str(out / "LiftBottle_touch.png"))
    assert grid is not None and grid.shape[0] > 300 and grid.shape[1] > 800  # rows of moments x 7 panels


def test_key_moments_pick_contact_shear_and_press():
    import numpy as np

    from vtrl.touch_figure import key_moments

    def obs(depth=0.0, shear=0.0):
        return {
            "tactile_depth_left": np.full((4, 3), depth, np.float32), "tactile_depth_right": np.zeros((4, 3), np.float32),
            "tactile_shear_left": np.full((4, 3, 2), shear, np.float32),
            "tactile_shear_right": np.zeros((4, 3, 2), np.float32),
        }

    episode = [obs(), obs(), obs(0.2), obs(0.9, 0.1), obs(0.5, 0.7), obs()]
    assert key_moments(episode) == {"start": 0, "first contact": 2, "deepest press": 3, "largest shear": 4, "end": 5}
    assert key_moments([obs(), obs()]) == {"start": 0, "end": 1}
