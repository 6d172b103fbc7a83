"""Indentation maps of the gel pads, measured by rays cast through each pad.

Each pad carries a virtual sensor camera at the back of the gel, inside its finger, as a GelSight
sensor has. One ray per pixel leaves the camera's centre towards a grid on the gel's contact surface
(so a pixel always shows the same point of the surface) and finds the nearest surface with ``mujoco.mj_multiRay`` (in C; geoms of the finger's own body, the gel
included, are ignored). A soft gel contact lets the object sink into the pad, so

    indentation = gel thickness - distance from the back face to the object, along the pad normal,

clipped to [0, thickness]: 0 where nothing is within the gel, which is what "no contact" means.
Rays are cast once per control step, never inside the physics sub-steps.

Only geoms inside the gel's volume can give a non-zero reading, and every such geom intersects the
pad geom and so is in MuJoCo's contact list. A pad with no contact therefore reads exactly zero
without casting a ray, and static geoms are only ray-tested when one of them touches the pad.
This needs the contact list of the current positions (the env runs ``mj_collision`` after the
sub-steps).

Image convention (both pads alike): row i runs along the finger from its tip (row 0) towards the
palm, column j runs along the hand's x axis. Seen from the object, the left image is the mirror of
the right one, as two facing sensors are.
"""

from __future__ import annotations

import mujoco
import numpy as np

#: Geom groups the rays see: 0 (visible collision geoms) and 3 (collision geoms hidden from the
#: camera); not 1 (the gripper itself, which can never be inside the other pad's gel) nor 2 (visual).
RAY_GROUPS = np.array([1, 0, 0, 1, 0, 0], dtype=np.uint8)


class GelPadSensor:
    """Indentation map (mm) of one gel pad geom.

    Args:
        model: the compiled model.
        pad_geom: name of the pad's box geom (half sizes: x across, y thickness, z along).
        inward: +1 or -1, the sign of the pad frame's y axis that points out of the gel towards
            the other finger (-1 for the left finger, +1 for the right one).
        shape: (rows, cols) of the map.
        camera_depth: distance (m) from the sensor camera to the pad's back face.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        pad_geom: str,
        inward: int,
        shape: tuple[int, int],
        camera_depth: float = 0.011,
    ):
        self.geom_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, pad_geom)
        if self.geom_id < 0:
            raise ValueError(f"no geom named {pad_geom!r} in the model; expected the gel pad of a finger")
        self.body_id = int(model.geom_bodyid[self.geom_id])
        half = model.geom_size[self.geom_id]  # (3,) half sizes: x across, y thickness, z along
        self.thickness = 2.0 * float(half[1])  # m
        rows, cols = shape
        self.shape = (rows, cols)
        if inward not in (-1, 1):
            raise ValueError(f"inward must be +1 or -1 (the pad's facing along its y axis), got {inward}")
        n = np.array([0.0, float(inward), 0.0])  # inward normal in the pad frame
        # Pixel centres on the gel's contact surface, in the pad frame: x across, z along (tip = -z).
        # Aiming the rays there maps each pixel to a fixed point of the surface, so an imprint
        # appears where the object touches, without the sensor camera's perspective shrinking it.
        xs = (np.arange(cols) + 0.5) / cols * 2.0 * half[0] - half[0]
        zs = (np.arange(rows) + 0.5) / rows * 2.0 * half[2] - half[2]
        zz, xx = np.meshgrid(zs, xs, indexing="ij")  # (rows, cols)
        surface = np.stack([xx, np.full_like(xx, n[1] * half[1]), zz], axis=-1).reshape(-1, 3)  # (N, 3)
        self._origin_local = -n * (half[1] + camera_depth)  # behind the back face
        rays = surface - self._origin_local  # (N, 3)
        self._dirs_local = rays / np.linalg.norm(rays, axis=1, keepdims=True)  # (N, 3) unit
        self._cos = self._dirs_local @ n  # (N,) cosine between each ray and the normal
        self._t0 = camera_depth / self._cos  # (N,) distance from the camera to the back face
        self._cutoff = float((camera_depth + 2.0 * self.thickness) / self._cos.min())
        n_rays = rows * cols
        self._geomid = np.empty(n_rays, dtype=np.int32)
        self._dist = np.empty(n_rays, dtype=np.float64)

    def read(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Indentation map in millimetres, (rows, cols) float32, 0 = no contact."""
        pairs = data.contact.geom[: data.ncon]  # (ncon, 2)
        touching = pairs[(pairs == self.geom_id).any(axis=1)].ravel()
        touching = touching[touching != self.geom_id]
        if touching.size == 0:
            return np.zeros(self.shape, dtype=np.float32)
        static = bool((model.body_weldid[model.geom_bodyid[touching]] == 0).any())
        rot = data.geom_xmat[self.geom_id].reshape(3, 3)  # pad frame -> world
        origin = data.geom_xpos[self.geom_id] + rot @ self._origin_local  # (3,)
        vec = (self._dirs_local @ rot.T).reshape(-1)  # (N*3,) world directions
        mujoco.mj_multiRay(
            model, data, origin, vec, RAY_GROUPS, static, self.body_id,
            self._geomid, self._dist, None, self._dist.size, self._cutoff,
        )
        depth = (self._dist - self._t0) * self._cos  # (N,) normal distance from the back face
        # No hit (-1), a hit beyond the gel, or one behind the sensor (never a gel contact): 0.
        depth[(self._geomid < 0) | (depth < 0.0)] = self.thickness
        indent = np.clip(self.thickness - depth, 0.0, None)
        indent *= 1000.0
        return indent.astype(np.float32).reshape(self.shape)
