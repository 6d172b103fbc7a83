"""Writing rollout videos (MP4 through OpenCV)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from encoders.atomic import write_atomic


def write_video(path: str | Path, frames: list[np.ndarray], fps: float, scale: int = 4) -> Path:
    """Write RGB frames (H, W, 3) uint8 as an MP4, each pixel enlarged ``scale`` times.

    The file appears under its name only when complete (``encoders.atomic.write_atomic``).
    """
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    h, w = frames[0].shape[:2]
    size = (w * scale, h * scale)

    def write(tmp: Path) -> None:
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

    return write_atomic(path, write)
