"""Rollout videos: H.264 in yuv420p (what browsers play), decoded back by PyAV to the frames written."""

import av
import numpy as np
import pytest

from vtrl.video import write_video

SCALE = 4


def moving_square(t: int, h: int = 16, w: int = 24) -> np.ndarray:
    """A frame (h, w, 3) uint8: a colour gradient with a white 4x4 square at column 2t."""
    y, x = np.mgrid[0:h, 0:w]
    frame = np.stack([x * 255 // (w - 1), y * 255 // (h - 1), np.full_like(x, 96)], -1).astype(np.uint8)
    frame[6:10, 2 * t: 2 * t + 4] = 255
    return frame


def decode(path) -> tuple[dict, list[np.ndarray]]:
    """The video stream's codec, pixel format, size and frame rate, and its frames (H, W, 3) uint8."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        info = {"codec": stream.codec_context.name, "pix_fmt": stream.codec_context.pix_fmt,
                "size": (stream.width, stream.height), "fps": stream.average_rate}
        return info, [f.to_ndarray(format="rgb24") for f in container.decode(stream)]


def test_video_is_h264_yuv420p_and_decodes_to_the_frames_written(tmp_path):
    frames = [moving_square(t) for t in range(9)]
    path = write_video(tmp_path / "rollout.mp4", frames, fps=20.0, scale=SCALE)
    info, decoded = decode(path)
    assert info == {"codec": "h264", "pix_fmt": "yuv420p", "size": (24 * SCALE, 16 * SCALE), "fps": 20}
    assert len(decoded) == len(frames)
    for t, image in enumerate(decoded):
        pixels = image.reshape(16, SCALE, 24, SCALE, 3).mean(axis=(1, 3))  # (16, 24, 3) each pixel's block
        errors = [np.abs(pixels - f).mean() for f in frames]
        assert errors[t] < 3.0, f"frame {t}: mean error {errors[t]:.2f} of 255"
        assert int(np.argmin(errors)) == t  # the frames come back in order, each its own
    assert not list(tmp_path.glob(".*partial*"))


def test_bad_frames_are_refused(tmp_path):
    with pytest.raises(ValueError, match="even frame size"):
        write_video(tmp_path / "odd.mp4", [moving_square(0, 15, 24)], fps=20.0, scale=1)
    with pytest.raises(ValueError, match="like the first"):
        write_video(tmp_path / "mixed.mp4", [moving_square(0), moving_square(0, 8, 8)], fps=20.0)
    assert not (tmp_path / "mixed.mp4").exists()
