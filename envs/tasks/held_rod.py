"""A rod-like object held between the pads (InsertHole's peg, InsertTube's tube): its pose in the grasp.

Both measures are in the hand's frame, so that the hand's own motion does not change them: a change
is the object turning or sliding between the pads, which a jam criterion can limit.
"""

from __future__ import annotations

import math

import numpy as np

from envs.rotations import quat_to_mat


def grasp_axial(hand_pos: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> float:
    """Distance (m) along the rod's ``axis`` (unit, from its centre towards its tip) from its ``centre``
    up to the tool centre point ``hand_pos``: it grows as the rod slides towards its tip in the grasp."""
    return float(np.dot(hand_pos - centre, -axis))


def in_hand_angle(hand_quat: np.ndarray, axis: np.ndarray) -> float:
    """Angle (rad) of the rod's ``axis`` in the hand's x-z plane, about the hand's y (the pads' normal);
    positive when the tip points towards the hand's -x."""
    local = quat_to_mat(hand_quat).T @ axis
    return math.atan2(-local[0], -local[2])
