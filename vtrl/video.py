"""Writing rollout videos: H.264 MP4 through PyAV, which browsers and W&B play.

The stream is H.264 (libx264) in yuv420p, the pixel format every browser decodes, with the index at the
front of the file (``+faststart``) so that a browser starts playing before the whole file has arrived.
yuv420p stores colour at half resolution, so each pixel is enlarged ``scale`` times first: with ``scale``
even, every source pixel covers whole 2x2 colour blocks and keeps its colour.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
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

    for frame in frames:
        if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
            raise ValueError(f"every frame must be {(h, w, 3)} uint8 like the first, found {frame.shape} {frame.dtype}")
    big = (cv2.resize(f, (width, height), interpolation=cv2.INTER_NEAREST) for f in frames)  # (H*scale, W*scale, 3)
    return write_atomic(path, lambda tmp: encode_h264(tmp, big, fps))


def encode_h264(path: str | Path, frames: Iterable[np.ndarray], fps: float, crf: int = CRF,
                pix_fmt: str = PIXEL_FORMAT) -> None:
    """Encode RGB frames (H, W, 3) uint8 of one even size as an H.264 stream in an MP4 at ``path``, frame i at
    time i / fps, with the index at the front (``+faststart``). Writes ``path`` in place: callers publish it."""
    frames = iter(frames)
    first = next(frames)
    h, w = first.shape[:2]
    with av.open(str(path), mode="w", format="mp4", options={"movflags": "+faststart"}) as container:
        stream = container.add_stream(CODEC, rate=Fraction(fps).limit_denominator(1001), options={"crf": str(crf)})
        stream.width, stream.height, stream.pix_fmt = w, h, pix_fmt
        for i, frame in enumerate(itertools.chain([first], frames)):
            picture = av.VideoFrame.from_ndarray(frame, format="rgb24")
            picture.pts = i
            container.mux(stream.encode(picture))
        container.mux(stream.encode())  # flush the encoder's delayed frames
