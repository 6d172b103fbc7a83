"""What the imprint of a rod held along the pads tells: the band's angle and offset on a pad.

A rod (InsertHole's peg, InsertTube's tube) held between the pads along the finger imprints a band
along the image rows of each pad. ``band_pose`` fits a line through the band's centre on each row:
its slope is the rod's angle in the hand about the pads' normal (both pads' image columns run along
the pad's x, so both pads see the same angle), its intercept the rod's offset across the pad.
"""

from __future__ import annotations

import numpy as np

#: The smallest band (rows of a pad with any indentation) whose pose is trusted.
MIN_BAND_ROWS = 6
#: Indentation (mm) below which a pixel counts as untouched when fitting the band.
BAND_DEPTH_MM = 0.02


def band_pose(depth: np.ndarray, mm_per_pixel: tuple[float, float]) -> tuple[float, float] | None:
    """Pose of the band imprinted on one pad: (angle, offset). ``angle`` (rad) is the slope of the
    band's centre line (mm along the pad's x) against the position along the finger (mm, towards
    the palm), ``offset`` (m) the centre line's x at the pad's centre; ``None`` if too few rows are
    touched to fit a line."""
    w = np.where(depth > BAND_DEPTH_MM, depth, 0.0)
    weight = w.sum(axis=1)
    rows = np.flatnonzero(weight > 0.0)
    if rows.size < MIN_BAND_ROWS:
        return None
    rows_n, cols_n = depth.shape
    x = ((w[rows] @ (np.arange(cols_n) + 0.5)) / weight[rows] - 0.5 * cols_n) * mm_per_pixel[1]
    z = ((rows + 0.5) - 0.5 * rows_n) * mm_per_pixel[0]
    zc = z - z.mean()
    slope = float(zc @ (x - x.mean()) / (zc @ zc))
    offset = float(x.mean() - slope * z.mean())
    return float(np.arctan(slope)), 1e-3 * offset
