"""The gel pads' indentation maps: one material model for every pad, driven by the measured force.

Geometry (GelSight Mini): each pad's active area is 18.6 mm along the finger (image rows, row 0 at
the fingertip) x 14.3 mm across it (image cols, along the pad's x axis); the gel is ``h`` = 4 mm
thick (the ``gel`` default class of ``assets/common.xml``; ManiSkill-ViTac's gel is 4 mm too).

Why not MuJoCo's penetration. The pad is a soft MuJoCo contact, which carries the physics (grip,
friction). Its penetration is not a material law: for the same force it scales with the contact's
effective mass, so the same press read 14x different pressures per mm across the v0 tasks. The
sensor therefore takes from MuJoCo only what it measures well, the pad's total normal contact force
``F`` (the normal rows of the pad contacts' constraint forces, as ``mj_contactForce`` reads them,
right after the physics sub-steps, where the contact list and the constraint forces belong
together) and the object's *shape* near the pad (rays), and computes the indentation with one
elastic law.

Material model: a Winkler (elastic-foundation) layer. Local pressure is proportional to local
indentation, ``p(x) = k d(x)``, with ``k = E / h`` (a thin layer of modulus E and thickness h
compressed under free lateral expansion):

    E = 0.5 MPa   silicone elastomer; GelSight gels are soft silicones with E of order 0.1-1 MPa;
                  chosen inside that range so that the tasks' grips (2-20 N, at most 40 N from the
                  finger servos) indent at most about 1.5 mm (LiftBottle's 33 N grip on its 25 mm
                  bottle: 1.5 mm);
    h = 4 mm      the gel's thickness;
    k = E / h = 0.125 N/mm^3.

With ``g(x)`` the gap between the undeformed gel surface and the object along the pad normal
(negative where MuJoCo lets the object into the gel), the object is pressed in rigidly by an offset
``s``: ``d(x) = clip(s - g(x), 0, h)``, and ``s`` solves the force balance

    k * A_px * sum_x d(x) = F          (A_px: the area of one pixel on the gel)

(``d`` is monotone in ``s``: water-filling, by Newton's method on the convex, piecewise-linear
volume of ``s``, exact once the set of loaded pixels stops changing). Consequences, the documented depths:
    sphere of radius R:     F = k V(cap) = pi k delta^2 (R - delta / 3), so for delta << R
                            delta = sqrt(F / (pi R k));
    flat face on area A:    uniform depth delta = F / (k A)  (the whole pad: A = 266 mm^2);
    cylinder, radius R, length L on the pad: delta = (3 F / (4 k L sqrt(2R)))^(2/3).
E.g. a 4 mm sphere needs 1.44 N for 1 mm; a flat face covering the pad, 20 N -> 0.60 mm; a 10 x 10
mm face at the servos' 40 N, 3.2 mm (small hard contacts at full force go deeper than 1.5 mm, as
real gels do). The depth saturates at ``h`` (the gel bottoms out on the rigid finger, which carries
the rest). Measured (tests/envs/test_gel.py, every task's pad): a 4 mm sphere at 1.44 N -> 1.02 mm,
at 6 N -> 2.15 mm (documented 1.00 and 2.16).

Rays. A sensor camera sits behind the gel, inside its finger, as in a GelSight. One ray per point of
a grid on the gel's contact surface (so a point always shows the same spot of the surface) finds the
nearest surface with ``mujoco.mj_multiRay`` (in C; the finger's own body is ignored). The rays see
objects from the sensor camera (an object MuJoCo let deeper than the gel is still seen) to their
cutoff, at least ``h`` beyond the gel's surface, so the shape around a contact is known beyond
MuJoCo's penetration. A hit beyond the cutoff is a miss: MuJoCo's cutoff only drops the geoms whose
bounding sphere lies beyond it, so a ray can hit a large geom far away (the table, half a metre
below), and such a gap collapsed the perspective step (next) onto the contact, a phantom imprint.
The camera's perspective is undone (a hit at gap g lies (1 + g / D) times as far from the optical
axis as its pixel's surface point, D = 15 mm from camera to surface: one fixed-point step). The ray
grid is coarser than the image (``ray_pitch_mm``, 0.8 mm by default, 23 x 18 rays: the gel's surface
cannot follow features much finer than its 4 mm thickness) and is bilinearly upsampled to the image
grid before the force balance, hits and misses interpolated apart (normalised interpolation) so that
an outline lies halfway between a hit and a miss; ``ray_pitch_mm=0`` casts one ray per pixel. A pad
with no contact in MuJoCo's list (of the current positions: the env runs ``mj_collision`` after the
sub-steps) or with no measured force reads exactly zero without a ray. ``GelPads`` reads the two
pads of a gripper together: the rays by MuJoCo, then everything after them (gaps, perspective,
interpolation, force balance) in one C pass per pad (``envs._sensor.indent``).

Image convention (both pads alike): row i runs along the finger from its tip (row 0) towards the
palm, column j runs along the pad's x axis. Seen from the object, the left image is the mirror of the
right one, as two facing sensors are.
"""

from __future__ import annotations

import mujoco
import numpy as np

from envs import _sensor

#: Geom groups the rays see: 0 (visible collision geoms) and 3 (collision geoms hidden from the
#: camera); not 1 (the gripper itself, which can never be inside the other pad's gel) nor 2 (visual).
RAY_GROUPS = np.array([1, 0, 0, 1, 0, 0], dtype=np.uint8)
#: The gel's Young's modulus (MPa = N/mm^2); see the module docstring.
GEL_MODULUS_MPA = 0.5
#: Default spacing (mm) of the ray grid on the gel surface.
RAY_PITCH_MM = 0.8
#: Largest in-plane gel displacement (mm) of the shear fields, per component (``envs.shear``).
MAX_SHEAR_MM = 1.5


def winkler_depth(gap_mm: np.ndarray, force_n: float, stiffness: float, pixel_area: float, thickness: float) -> np.ndarray:
    """Indentation (mm, same shape as ``gap_mm``) of a Winkler layer pressed by a rigid body.

    ``gap_mm``: the body's gap to the undeformed surface per pixel (mm, negative inside);
    ``force_n``: total normal force (N); ``stiffness``: k (N/mm^3); ``pixel_area``: mm^2;
    ``thickness``: the depth at which the gel bottoms out (mm).
    Solves ``stiffness * pixel_area * sum(clip(s - gap, 0, thickness)) = force_n`` for ``s``
    (water-filling, ``envs._sensor``).
    """
    gap = np.ascontiguousarray(gap_mm, np.float32)
    volume = np.array([max(force_n, 0.0) / (stiffness * pixel_area)])
    out = np.empty(gap.shape, np.float32)
    _sensor.winkler(gap, 1, gap.size, volume, thickness, out)
    return out


class GelPadSensor:
    """The geometry of one gel pad geom and its rays; ``GelPads`` reads the pads of a gripper.

    Args:
        model: the compiled model.
        pad_geom: name of the pad's box geom (half sizes: x across, y thickness, z along).
        inward: +1 or -1, the sign of the pad frame's y axis that points out of the gel towards
            the other finger (-1 for the left finger, +1 for the right one).
        shape: (rows, cols) of the map.
        ray_pitch_mm: spacing of the ray grid on the gel (0 = one ray per pixel).
        camera_depth: distance (m) from the sensor camera to the pad's back face.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        pad_geom: str,
        inward: int,
        shape: tuple[int, int],
        ray_pitch_mm: float = RAY_PITCH_MM,
        camera_depth: float = 0.011,
    ):
        self.geom_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, pad_geom)
        if self.geom_id < 0:
            raise ValueError(f"no geom named {pad_geom!r} in the model; expected the gel pad of a finger")
        if inward not in (-1, 1):
            raise ValueError(f"inward must be +1 or -1 (the pad's facing along its y axis), got {inward}")
        self.body_id = int(model.geom_bodyid[self.geom_id])
        self.inward = inward
        half = model.geom_size[self.geom_id]  # (3,) half sizes: x across, y thickness, z along
        self.half_size = np.array(half, dtype=np.float64)
        self.thickness = 2.0 * float(half[1])  # m
        rows, cols = shape
        self.shape = (rows, cols)
        self.mm_per_pixel = (2000.0 * float(half[2]) / rows, 2000.0 * float(half[0]) / cols)  # (row, col)
        self.pixel_area = self.mm_per_pixel[0] * self.mm_per_pixel[1]  # mm^2
        self.stiffness = GEL_MODULUS_MPA / (1000.0 * self.thickness)  # k = E / h, N/mm^3
        # The ray grid: an integer-free choice of its size; it spans the same area as the image.
        if ray_pitch_mm < 0:
            raise ValueError(f"ray_pitch_mm must be >= 0 (0 = one ray per pixel), got {ray_pitch_mm}")
        if ray_pitch_mm == 0:
            self.ray_shape = (rows, cols)
        else:
            self.ray_shape = tuple(
                int(min(n, max(2, round(2000.0 * float(h) / ray_pitch_mm)))) for n, h in ((rows, half[2]), (cols, half[0]))
            )
        rr, rc = self.ray_shape
        n = np.array([0.0, float(inward), 0.0])  # inward normal in the pad frame
        xs = (np.arange(rc) + 0.5) / rc * 2.0 * half[0] - half[0]
        zs = (np.arange(rr) + 0.5) / rr * 2.0 * half[2] - half[2]
        zz, xx = np.meshgrid(zs, xs, indexing="ij")  # (rr, rc)
        surface = np.stack([xx, np.full_like(xx, n[1] * half[1]), zz], axis=-1).reshape(-1, 3)  # (N, 3)
        self._origin_local = -n * (half[1] + camera_depth)  # behind the back face
        rays = surface - self._origin_local  # (N, 3)
        self._dirs_local = rays / np.linalg.norm(rays, axis=1, keepdims=True)  # (N, 3) unit
        self._origin, self._vec = np.empty(3), np.empty_like(self._dirs_local)  # ``cast``'s world frame
        self._cos = self._dirs_local @ n  # (N,) cosine between each ray and the normal
        self._t0 = camera_depth / self._cos  # (N,) distance from the camera to the back face
        self._cutoff = float((camera_depth + 2.0 * self.thickness) / self._cos.min())
        self._thickness_mm = 1000.0 * self.thickness
        self._inv_surface_mm = np.float32(1.0 / (1000.0 * (camera_depth + self.thickness)))
        # Image pixel centres in ray-grid index units (col, row), relative to the grid's centre.
        centre = np.array([(rc - 1) / 2.0, (rr - 1) / 2.0], np.float32)
        ri = (np.arange(rows, dtype=np.float32) + 0.5) * (rr / rows) - 0.5
        ci = (np.arange(cols, dtype=np.float32) + 0.5) * (rc / cols) - 0.5
        ri, ci = np.meshgrid(ri, ci, indexing="ij")
        self._offsets = np.stack([ci, ri], axis=-1) - centre  # (rows, cols, 2)
        # Pixel centres of the image on the gel surface, pad frame, mm: x across (cols), z along (rows).
        px = (np.arange(cols) + 0.5) * self.mm_per_pixel[1] - 1000.0 * half[0]
        pz = (np.arange(rows) + 0.5) * self.mm_per_pixel[0] - 1000.0 * half[2]
        self.pixel_x, self.pixel_z = np.meshgrid(px.astype(np.float32), pz.astype(np.float32))  # (rows, cols)
        self.normal_force = 0.0  # N, set by ``GelPads.capture``
        self.partner_body = -1  # the body carrying most of the pad's normal force

    def cast(self, model: mujoco.MjModel, data: mujoco.MjData, static: bool, geomid: np.ndarray, dist: np.ndarray) -> None:
        """Cast this pad's rays into ``geomid`` and ``dist`` (each (N,), N = rays)."""
        g, origin, vec = self.geom_id, self._origin, self._vec  # (3,), (N, 3): the world frame (MuJoCo's products)
        _sensor.ray_frame(data.geom_xmat[g], data.geom_xpos[g], self._origin_local, self._dirs_local, origin, vec)
        # (mj_multiRay's cutoff only drops the geoms whose bounding sphere lies beyond it: a ray can still
        # report a farther hit on a geom that reaches inside it, the table half a metre away; the
        # indentation kernel counts such a hit as a miss.)
        mujoco.mj_multiRay(model, data, origin, vec.reshape(-1), RAY_GROUPS, static, self.body_id, geomid, dist, None, dist.size, self._cutoff)


class GelPads:
    """The pads of one gripper, read together (one C call serves all pads; they share their shape
    and ray grid). Per control step: ``capture`` right after the physics sub-steps,
    then ``read`` on the state of the current positions (after ``mj_collision``).

    Args:
        model: the compiled model.
        pads: the pads' ``GelPadSensor``s (same shape and ray grid).
    """

    def __init__(self, model: mujoco.MjModel, pads: list[GelPadSensor]):
        self.pads = list(pads)
        first = self.pads[0]
        if any(p.shape != first.shape or p.ray_shape != first.ray_shape for p in self.pads):
            raise ValueError("all pads of a GelPads must share their shape and ray grid")
        n_pads, (rr, rc), (rows, cols) = len(self.pads), first.ray_shape, first.shape
        self.shape = first.shape
        self._pad_of = {pad.geom_id: p for p, pad in enumerate(self.pads)}  # geom id -> pad index
        self._elliptic = model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._geom_body = model.geom_bodyid.tolist()
        self._static_geoms = frozenset(np.flatnonzero(model.body_weldid[model.geom_bodyid] == 0).tolist())  # welded to the world
        self._force6 = np.zeros(6)
        self.normal_force = np.zeros(n_pads)
        self._geomid = np.full((n_pads, rr * rc), -1, np.int32)  # the rays' hits (-1: none) and distances (m)
        self._dist = np.zeros((n_pads, rr * rc))
        # gap (mm) = dist * a - b, per pad and ray
        self._gap_a = np.stack([p._cos * 1000.0 for p in self.pads])
        self._gap_b = np.stack([(p._t0 * p._cos + p.thickness) * 1000.0 for p in self.pads])
        self._gap_floor = float(-0.5 / first._inv_surface_mm)  # the perspective's gaps are floored here (mm)
        self._inv_surface_mm = float(first._inv_surface_mm)
        self._offsets = np.ascontiguousarray(first._offsets, np.float32)  # (rows, cols, 2 = x, y) from the ray grid's centre
        self._thickness_mm = first._thickness_mm
        self._volume_scale = [1.0 / (p.stiffness * p.pixel_area) for p in self.pads]  # mm per N (Python floats)
        self._cutoff = np.array([p._cutoff for p in self.pads])  # m: each pad's rays' hits beyond it are misses
        self._contact = np.zeros(n_pads, np.int32)
        #: Each pad's number of pixels in contact (indentation > 0) in the last ``read``.
        self.contact_pixels = [0] * n_pads

    def capture(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Record each pad's total normal contact force (N) and its main partner body (the one
        carrying most of that force). Call right after the physics sub-steps, where
        ``data.contact`` and ``data.efc_force`` belong to the same state."""
        n = data.ncon
        totals, best, partner = [0.0] * len(self.pads), [0.0] * len(self.pads), [-1] * len(self.pads)
        if n:
            contact, efc_force = data.contact, data.efc_force
            # A few contacts: a Python loop over them is cheaper than NumPy's calls.
            for i, ((g1, g2), address) in enumerate(zip(contact.geom[:n].tolist(), contact.efc_address[:n].tolist())):
                p1, p2 = self._pad_of.get(g1), self._pad_of.get(g2)
                if (p1 is None and p2 is None) or address < 0:
                    continue
                if self._elliptic:  # the normal force is the first row of the contact's constraint
                    fn = float(efc_force[address])
                else:
                    mujoco.mj_contactForce(model, data, i, self._force6)
                    fn = float(self._force6[0])
                for p, other in ((p1, g2), (p2, g1)):
                    if p is not None:
                        totals[p] += fn
                        if fn > best[p]:
                            best[p], partner[p] = fn, self._geom_body[other]
        for p, pad in enumerate(self.pads):
            pad.normal_force = self.normal_force[p] = totals[p]
            pad.partner_body = partner[p]

    def _cast(self, model: mujoco.MjModel, data: mujoco.MjData, touching: list[bool], static: bool) -> None:
        """Cast the rays of the pads that ``touching`` marks into ``_geomid`` and ``_dist`` (the
        others keep what they last read: ``envs._sensor.indent`` ignores them). ``static``: whether
        a static geom touches a pad (then the rays test them)."""
        for p, pad in enumerate(self.pads):
            if touching[p]:
                pad.cast(model, data, static, self._geomid[p], self._dist[p])

    def read(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        """Indentation maps in millimetres, (P, rows, cols) float32, 0 = no contact."""
        n_pads, (rows, cols) = len(self.pads), self.shape
        touching, static = [False] * n_pads, False
        for pair in data.contact.geom[: data.ncon].tolist():  # a few contacts: Python is cheaper than NumPy here
            on_pad = False
            for g in pair:
                p = self._pad_of.get(g)
                if p is not None:
                    touching[p] = on_pad = True
            static = static or (on_pad and not self._static_geoms.isdisjoint(pair))
        volume = [f * scale if t and f > 0.0 else 0.0 for t, f, scale in zip(touching, self.normal_force.tolist(), self._volume_scale)]
        touching = [v > 0.0 for v in volume]
        if not any(touching):
            self.contact_pixels = [0] * n_pads
            return np.zeros((n_pads, rows, cols), np.float32)
        self._cast(model, data, touching, static)
        (rr, rc), depth = self.pads[0].ray_shape, np.empty((n_pads, rows, cols), np.float32)
        _sensor.indent(self._dist, self._geomid, self._cutoff, self._gap_a, self._gap_b, np.array(volume), self._offsets,
                       rr, rc, rows, cols, self._gap_floor, self._inv_surface_mm, self._thickness_mm, depth, self._contact)
        self.contact_pixels = self._contact.tolist()
        return depth
