"""A picture of what touch shows: camera, tactile image, indentation and shear at an episode's key moments.

``key_moments(observations)`` picks the steps worth showing (the first contact, the largest shear,
the deepest press, the last step); ``touch_grid(observations, steps, path)`` draws one row per step
and one column per signal (camera; left and right tactile images; left and right indentation maps, mm;
left and right shear fields, arrows on the magnitude in mm) and writes a PNG. ``recipes/demo --grids``
makes one per task for the docs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from envs.touch import in_contact


def _shear(obs: dict) -> float:
    return float(max(np.abs(obs[f"tactile_shear_{s}"]).max() for s in ("left", "right")))


def _depth(obs: dict) -> float:
    return float(max(obs[f"tactile_depth_{s}"].max() for s in ("left", "right")))


def key_moments(observations: list[dict]) -> dict[str, int]:
    """Label -> step: the first step, the first contact, the largest shear, the deepest press, the last
    step (labels whose step another label already shows are dropped)."""
    moments = {"start": 0}
    contact = [t for t, obs in enumerate(observations) if in_contact(obs)]
    if contact:
        moments["first contact"] = contact[0]
        moments["largest shear"] = max(contact, key=lambda t: _shear(observations[t]))
        moments["deepest press"] = max(contact, key=lambda t: _depth(observations[t]))
    moments["end"] = len(observations) - 1
    first_label: dict[int, str] = {}
    for label, step in moments.items():
        first_label.setdefault(step, label)
    return {label: step for step, label in sorted(first_label.items())}


def touch_grid(observations: list[dict], moments: dict[str, int], path: str | Path, title: str = "") -> Path:
    """Write the grid of ``moments`` (label -> step) of ``observations`` to ``path`` (PNG)."""
    columns = ["camera", "tactile L", "tactile R", "depth L (mm)", "depth R (mm)", "shear L (mm)", "shear R (mm)"]
    depth_max = max(1e-3, max(_depth(observations[t]) for t in moments.values()))
    shear_max = max(1e-3, max(_shear(observations[t]) for t in moments.values()))
    fig = Figure(figsize=(1.6 * len(columns), 1.8 * len(moments) + 0.4), dpi=100)
    axes = fig.subplots(len(moments), len(columns), squeeze=False)
    for row, (label, step) in enumerate(moments.items()):
        obs = observations[step]
        panels = [obs["rgb"], obs["tactile_left"], obs["tactile_right"]]
        for col, image in enumerate(panels):
            axes[row, col].imshow(image)
        for col, side in ((3, "left"), (4, "right")):
            im = axes[row, col].imshow(obs[f"tactile_depth_{side}"], cmap="magma", vmin=0.0, vmax=depth_max)
        for col, side in ((5, "left"), (6, "right")):
            field = obs[f"tactile_shear_{side}"]  # (h, w, 2): [..., 0] along columns, [..., 1] along rows
            magnitude = np.linalg.norm(field, axis=-1)
            axes[row, col].imshow(magnitude, cmap="viridis", vmin=0.0, vmax=shear_max)
            h, w = magnitude.shape
            ys, xs = np.mgrid[2:h:4, 2:w:4]
            axes[row, col].quiver(xs, ys, field[ys, xs, 0], field[ys, xs, 1], color="white",
                                  angles="xy", scale_units="xy", scale=shear_max / 3.0, width=0.012)
        axes[row, 0].set_ylabel(f"{label}\nstep {step}", fontsize=8)
        for col in range(len(columns)):
            axes[row, col].set_xticks([])
            axes[row, col].set_yticks([])
            if row == 0:
                axes[row, col].set_title(columns[col], fontsize=8)
    fig.suptitle(f"{title}  (depth scale 0-{depth_max:.2f} mm, shear 0-{shear_max:.2f} mm)", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path
