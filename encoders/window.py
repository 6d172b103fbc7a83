"""Checks of a window batch (a dict, a TensorDict or anything indexable by key) against the config.

The batch contract: ``rgb`` (B, L, H, W, 3) uint8; ``tactile_left``/``tactile_right`` (B, L, h, w, 3)
uint8; ``tactile_depth_left``/``_right`` (B, L, h, w) float32; ``delta_depth_left``/``_right``
(B, L-1, h, w) float32 (D[:, 1:] - D[:, :-1]); ``task_id`` (B,) int64. Slots are oldest first.
"""

from __future__ import annotations

import torch

from encoders.config import VTMuseConfig


def expected_shapes(cfg: VTMuseConfig) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
    """key -> (shape without the batch dimension, dtype)."""
    L, S, (h, w) = cfg.window_length, cfg.image_size, cfg.tactile_size
    return {
        "rgb": ((L, S, S, 3), torch.uint8),
        "tactile_left": ((L, h, w, 3), torch.uint8),
        "tactile_right": ((L, h, w, 3), torch.uint8),
        "tactile_depth_left": ((L, h, w), torch.float32),
        "tactile_depth_right": ((L, h, w), torch.float32),
        "delta_depth_left": ((L - 1, h, w), torch.float32),
        "delta_depth_right": ((L - 1, h, w), torch.float32),
        "task_id": ((), torch.int64),
    }


def read_window(batch, cfg: VTMuseConfig, keys: tuple[str, ...]) -> dict[str, torch.Tensor]:
    """The ``keys`` of ``batch`` as a dict, each checked for shape and dtype, with one batch size."""
    specs = expected_shapes(cfg)
    out, batch_size = {}, None
    for key in keys:
        try:
            value = batch[key]
        except KeyError:
            raise KeyError(f"window batch lacks {key!r}; the encoder needs {list(keys)}") from None
        shape, dtype = specs[key]
        if not isinstance(value, torch.Tensor) or value.dtype != dtype or tuple(value.shape[1:]) != shape:
            found = f"{tuple(value.shape)} {value.dtype}" if isinstance(value, torch.Tensor) else type(value).__name__
            raise ValueError(
                f"window batch {key!r}: expected (B, {', '.join(map(str, shape))}) {dtype}, found {found}; "
                f"the config (window_length={cfg.window_length}, image_size={cfg.image_size}, "
                f"tactile_size={cfg.tactile_size}) must match the dataset"
            )
        if batch_size is not None and value.shape[0] != batch_size:
            raise ValueError(f"window batch {key!r} has batch size {value.shape[0]}, {keys[0]!r} has {batch_size}")
        batch_size = value.shape[0]
        out[key] = value
    return out


def flat_frames(x: torch.Tensor) -> torch.Tensor:
    """(B, L, ...) -> (B * L, ...)."""
    return x.reshape(x.shape[0] * x.shape[1], *x.shape[2:])
