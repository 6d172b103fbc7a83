"""What the tactile sensors report about contact: ``in_contact(obs)``, whether a pad touches anything, and
``blank_touch(obs)``, what they report without contact."""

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


def in_contact(obs: dict) -> bool:
    """Whether either gel pad is indented in ``obs`` (an observation with ``tactile_depth_left``/``_right``):
    the envs' contact signal (indentation 0 = no contact), the one the shear fields start from."""
    return bool(obs["tactile_depth_left"].any() or obs["tactile_depth_right"].any())
