"""Writing rollout videos (MP4 through OpenCV)."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np


def write_video(path: str | Path, frames: list[np.ndarray], fps: float, scale: int = 4) -> Path:
    """Write RGB frames (H, W, 3) uint8 as an MP4, each pixel enlarged ``scale`` times.

    The file appears under its name only when complete (written aside, then renamed).
    """
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    size = (w * scale, h * scale)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV could not open a video writer for {tmp} (codec mp4v)")
    try:
        for frame in frames:
            if frame.shape[:2] != (h, w):
                raise ValueError(f"all frames must be {(h, w)}, got {frame.shape[:2]}")
            big = cv2.resize(frame, size, interpolation=cv2.INTER_NEAREST)
            writer.write(cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    os.replace(tmp, path)
    return path
