"""Quaternion helpers (MuJoCo's w, x, y, z order) used by the base env and the experts."""

from __future__ import annotations

import math

import mujoco
import numpy as np


def rotvec_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) -> unit quaternion (4,)."""
    quat = np.empty(4)
    angle = math.sqrt(rotvec.dot(rotvec))  # np.linalg.norm's value, without its overhead
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    mujoco.mju_axisAngle2Quat(quat, rotvec / angle, angle)
    return quat


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def quat_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector r with rotvec_to_quat(r) * current = target (shortest way)."""
    local = np.empty(3)
    mujoco.mju_subQuat(local, target, current)  # current * quat(local) = target
    return quat_to_mat(current) @ local


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def canonical(quat: np.ndarray) -> np.ndarray:
    """The same rotation with w >= 0, so that observations do not jump between q and -q."""
    return -quat if quat[0] < 0 else quat
