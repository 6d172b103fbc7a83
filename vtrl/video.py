"""Writing rollout videos: H.264 MP4 through PyAV, which browsers and W&B play.

The stream is H.264 (libx264) in yuv420p, the pixel format every browser decodes, with the index at the
front of the file (``+faststart``) so that a browser starts playing before the whole file has arrived.
yuv420p stores colour at half resolution, so each pixel is enlarged ``scale`` times first: with ``scale``
even, every source pixel covers whole 2x2 colour blocks and keeps its colour.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

from encoders.atomic import write_atomic

CODEC, PIXEL_FORMAT = "libx264", "yuv420p"
#: x264's constant rate factor: 0 lossless, 23 its default, 18 "visually lossless"; small frames stay small.
CRF = 18


def write_video(path: str | Path, frames: list[np.ndarray], fps: float, scale: int = 4) -> Path:
    """Write RGB frames (H, W, 3) uint8 as an H.264 MP4, each pixel enlarged ``scale`` times.

    The file appears under its name only when complete (``encoders.atomic.write_atomic``).
    """
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    h, w = frames[0].shape[:2]
    width, height = w * scale, h * scale
    if width % 2 or height % 2:
        raise ValueError(f"H.264 in {PIXEL_FORMAT} needs an even frame size, found {width}x{height} "
                         f"({w}x{h} pixels, scale {scale}): pass an even scale")

    def write(tmp: Path) -> None:
        with av.open(str(tmp), mode="w", format="mp4", options={"movflags": "+faststart"}) as container:
            stream = container.add_stream(CODEC, rate=Fraction(fps).limit_denominator(1000),
                                          options={"crf": str(CRF)})
            stream.width, stream.height, stream.pix_fmt = width, height, PIXEL_FORMAT
            for frame in frames:
                if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
                    raise ValueError(f"every frame must be {(h, w, 3)} uint8 like the first, found {frame.shape} "
                                     f"{frame.dtype}")
                big = cv2.resize(frame, (width, height), interpolation=cv2.INTER_NEAREST)  # (H*scale, W*scale, 3)
                container.mux(stream.encode(av.VideoFrame.from_ndarray(big, format="rgb24")))
            container.mux(stream.encode())  # flush the encoder's delayed frames

    return write_atomic(path, write)
