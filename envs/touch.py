"""What a tactile sensor without contact reports: ``blank_touch(obs)``."""

from __future__ import annotations

import numpy as np

from envs.gel_shading import no_contact_image

TOUCH_PREFIX = "tactile_"


def blank_touch(obs: dict) -> dict:
    """A copy of ``obs`` whose touch reads as no contact: each tactile image is the gel's
    no-contact image (markers at rest, no noise), indentation maps and shear fields are zero. The
    other keys are returned as they are (not copied)."""
    out = dict(obs)
    for key, value in obs.items():
        if not key.startswith(TOUCH_PREFIX):
            continue
        if key.startswith("tactile_depth_") or key.startswith("tactile_shear_"):
            out[key] = np.zeros_like(value)
        else:
            out[key] = no_contact_image(value.shape[:2])
    return out
