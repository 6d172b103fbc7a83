"""In-plane gel displacement (shear) of a pad: where the gel's surface points have moved since contact.

Anchor: FOTS's marker-motion model (Zhao et al., RA-L 2024): markers inside the contact follow the
object's in-plane motion relative to the gel (translation ``Delta s`` and twist ``Delta theta``, each
clipped to a maximum), and markers outside it move by an amount that decays with their distance from
the contact. FOTS decays ``exp(-lambda ||M - G||^2)`` around the object's origin G and calibrates
lambda per sensor; its dilation term (markers pushed outwards by a normal press) is left out here,
so that a pure normal press reads zero shear.

Ours, per pad and per control step:

* **Onset.** When the pad starts to carry a normal force, the pose of its main partner body (the one
  carrying most of the pad's normal force, ``GelPadSensor.partner_body``) in the pad frame is stored:
  rotation ``R0``, position ``c0``.
* **Inside the contact** (pixels with indentation > 0) the gel sticks to the object. The material
  point of the object that is now under pixel ``p`` (a point of the gel surface, pad frame) was at
  ``p0 = c0 + R0 R^T (p - c)`` at onset (``R``, ``c``: the body's pose now). The gel there has moved
  by ``u(p) = p - p0``, projected on the pad plane: translation and in-plane rotation (torque) of the
  object relative to the pad, and the in-plane part of a tilt. A motion along the pad normal (a press)
  gives ``u = 0``.
* **Outside the contact** ``u`` (the same rigid motion, extrapolated) decays as
  ``exp(-dist / lambda)``, ``dist`` the distance (mm) to the nearest contact pixel,
  ``lambda = DECAY_MM`` = 2 mm (about half the gel's thickness, the depth over which a surface
  traction spreads in an elastic layer); tabulated at 1/16 pixel, so that the field is bit-for-bit
  the same for the same seed.
* **Stick limit and slip.** The gel holds at most ``STICK_MM`` = 1.5 mm of displacement inside the
  contact. Beyond it the contact slips: the anchor is moved towards the current pose until the
  largest displacement inside the contact is back at the limit (so a steady slide shows markers
  held at the limit, as a slipping GelSight does).
* **Release.** When the pad carries no normal force, or its main partner changes, the field is
  zero and the next contact anchors afresh.

Output: (rows, cols, 2) float32 mm; ``[..., 0]`` along the image columns (pad x), ``[..., 1]`` along
the rows (towards the palm, pad z). Both pads use their own frames, so a slide of the object towards
the palm reads ``[..., 1] > 0`` on both.

How to read it (relative pad-object motion before the camera sees the object move). The field is
the object's motion *relative to the pad* since contact began, so it moves as soon as MuJoCo's
soft contact lets the object creep or slip in the grasp (sub-millimetre, well before the object's
motion is visible at 64 px), and it saturates at ``STICK_MM`` when the object slips:
  - a key that resists a pull stays while the pads move on with the hand (up, away from the tip):
    the key moves towards the fingertips in the pad frame, ``[..., 1] < 0`` on both pads;
  - an object pushed into the hand (a peg meeting a wall or the bottom of a hole, a key pushed
    down) moves towards the palm: ``[..., 1] > 0`` on both pads;
  - a held weight creeps towards the fingertips under gravity: ``[..., 1]`` slowly negative
    (InsertHole's peg: about -0.015 mm per step);
  - a torque about the pad normal (an off-centre centre of mass, a key turned against its stop)
    turns the object in the grasp: the field rotates about the contact, ``u = theta (z, -x)`` with
    (x, z) from the centre of rotation, so ``[..., 0]`` has opposite signs at the two ends of the
    contact along the rows and ``[..., 1]`` at the two ends along the columns. The two pads' frames
    share their axes, so a twist about the closing axis shows as the same field in both images
    (seen from the object, one image is the mirror of the other).
  Useful features: the mean of ``[..., 1]`` over the contact (pull / push along the finger), the mean
  of ``[..., 0]`` (sideways), and the curl (rotation) ``mean(z u_x - x u_z) / mean(x^2 + z^2)``.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

from envs import _sensor
from envs.tactile import MAX_SHEAR_MM, GelPadSensor

#: Decay length (mm) of the displacement outside the contact.
DECAY_MM = 2.0
#: Largest displacement (mm) inside the contact before the contact slips.
STICK_MM = MAX_SHEAR_MM
_STEPS = 16  # table bins per pixel of distance


class ShearFields:
    """The shear fields of a gripper's pads (see the module docstring), computed together.

    Args:
        pads: the pads' ``GelPadSensor``s (geometry and the partner body each measured).
    """

    def __init__(self, pads: list[GelPadSensor]):
        self.pads = list(pads)
        rows, cols = self.pads[0].shape
        self.shape = (rows, cols)
        self._surface_y = [1000.0 * p.inward * p.half_size[1] for p in self.pads]  # mm, gel surface, pad frame
        first = self.pads[0]
        # Pixel positions on the gel surface, mm, pad frame, (1, N) each; the same for all pads.
        self._x = first.pixel_x.reshape(-1).copy()
        self._z = first.pixel_z.reshape(-1).copy()
        pitch = 0.5 * (first.mm_per_pixel[0] + first.mm_per_pixel[1])  # mm per pixel
        # exp(-dist / DECAY_MM) at the lower edges of 1/16-pixel bins (1 inside the contact), out
        # to 12 decay lengths.
        bins = np.arange(int(12 * DECAY_MM / pitch * _STEPS) + 1) / _STEPS
        self._weights = np.exp(-bins * pitch / DECAY_MM).astype(np.float32)
        self._coeffs = np.zeros((3, 2 * len(self.pads)), np.float32)
        self._peaks = np.zeros(len(self.pads))  # each pad's largest displacement inside its contact, mm
        self._gain = np.zeros(len(self.pads), np.float32)  # each field's factor (``update``)
        self._rot = [np.empty((3, 3)) for _ in self.pads]  # each pad's partner pose now (``_pose``)
        self._pos = [np.empty(3) for _ in self.pads]
        self.reset()

    def reset(self) -> None:
        n = len(self.pads)
        self._body = [-1] * n
        self._r0 = [np.eye(3) for _ in range(n)]
        self._c0 = [np.zeros(3) for _ in range(n)]

    def _pose(self, data: mujoco.MjData, p: int, body: int) -> tuple[np.ndarray, np.ndarray]:
        """The body's rotation (3, 3) and position (3,) mm in pad ``p``'s frame (in C, plain
        products: the observation must be the same for the same seed), in the pad's buffers
        (rewritten by the next call: copy what is kept)."""
        g, rot, pos = self.pads[p].geom_id, self._rot[p], self._pos[p]
        _sensor.shear_pose(data.geom_xmat[g], data.geom_xpos[g], data.xmat[body], data.xpos[body], rot, pos)
        return rot, pos

    def _set_coeffs(self, p: int, rot: np.ndarray, pos: np.ndarray) -> None:
        """Pad ``p``'s displacement ``u = p - p0`` (x and z), ``p0 = m p + t``, ``m = R0 R^T``,
        ``t = c0 - m c``, as an affine map of the pixel's (x, z, 1): columns 2p, 2p + 1."""
        _sensor.shear_coeffs(self._r0[p], self._c0[p], rot, pos, self._surface_y[p], p, len(self.pads), self._coeffs)

    def update(self, data: mujoco.MjData, depth: np.ndarray, contact_pixels: list[int]) -> np.ndarray:
        """The fields (P, rows, cols, 2) float32 mm for the current state and indentation maps
        (P, rows, cols), with each map's number of pixels in contact (``GelPads.contact_pixels``).
        The per-pixel work (the affine field, its peak inside the contact, the decay outside it, the
        clip) is in C (``envs._sensor``), in float32."""
        n_pads, (rows, cols) = len(self.pads), self.shape
        n = rows * cols
        depth = np.ascontiguousarray(depth, np.float32)
        self._coeffs.fill(0.0)
        live = []
        for p, pad in enumerate(self.pads):
            body = pad.partner_body
            if body < 0 or not contact_pixels[p]:
                self._body[p] = -1
                continue
            rot, pos = self._pose(data, p, body)
            if body != self._body[p]:  # onset (or a new partner): anchor here, zero displacement
                self._body[p], self._r0[p], self._c0[p] = body, rot.copy(), pos.copy()
                continue
            self._set_coeffs(p, rot, pos)
            live.append((p, rot, pos))
        if not live:
            return np.zeros((n_pads, rows, cols, 2), np.float32)
        _sensor.shear_peaks(depth, self._coeffs, self._x, self._z, n_pads, n, self._peaks)  # (P,) mm inside the contact
        peaks = self._peaks.tolist()
        gain = [0.0] * n_pads  # each field's factor: 0 = no live field
        slipped = []
        for p, rot, pos in live:
            gain[p] = 1.0
            if peaks[p] > STICK_MM:  # slip: move the anchor towards the pose now
                keep = STICK_MM / peaks[p]  # the fraction of the relative motion that stays
                rel = np.empty((3, 3))
                mujoco.mju_mulMatMatT(rel, rot, self._r0[p])
                rel, _ = cv2.Rodrigues(rel)  # rotation vector from the anchor to now
                step, _ = cv2.Rodrigues(rel * (1.0 - keep))
                anchor = np.empty((3, 3))
                mujoco.mju_mulMatMat(anchor, np.ascontiguousarray(step), self._r0[p])
                self._r0[p] = anchor
                self._c0[p] = self._c0[p] + (1.0 - keep) * (pos - self._c0[p])
                self._set_coeffs(p, rot, pos)
                slipped.append(p)
        if slipped:
            _sensor.shear_peaks(depth, self._coeffs, self._x, self._z, n_pads, n, self._peaks)  # after the anchors moved
            peaks = self._peaks.tolist()
            for p in slipped:
                if peaks[p] > STICK_MM:  # the rotation's lever arm made the step approximate: scale exactly
                    gain[p] = STICK_MM / peaks[p]
        self._gain[:] = gain
        u = np.empty((n_pads, rows, cols, 2), np.float32)
        _sensor.shear_field(depth, self._coeffs, self._gain, self._x, self._z, self._weights, n_pads, _STEPS, MAX_SHEAR_MM, rows, cols, u)
        return u
