"""Insert Hole: push a held peg into a hole whose tilt only touch can reveal."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import quat_to_mat

PEG_RADIUS = 0.008  # m
PEG_HALF_LENGTH = 0.050  # m, centre to tip (capsule: 42 mm cylinder half length + 8 mm cap)
BORE_HALF_WIDTH = 0.0105  # m, inner half width of the square bore (2.5 mm clearance)
BORE_LENGTH = 0.050  # m, entry centre to floor along the axis
HOUSING_TOP = 0.070  # m, height of the housing's top face (fixture frame)
ENTRY_BELOW_TOP = 0.008  # m, the entry centre E (tilt pivot) lies this far below the top face
GRASP_FROM_CENTRE = 0.030  # m, nominal distance from the peg's centre up to the tool centre point

#: Defaults of the randomised variables; each can be overridden through ``config.extra[key]``.
DEFAULTS = {
    "tilt_range": (-np.pi / 6.0, np.pi / 6.0),  # rad, about world y
    "fixture_x_range": (-0.04, 0.04),  # m
    "fixture_y_range": (-0.03, 0.03),  # m
    "hand_offset_range": (-0.03, 0.03),  # m, hand xy relative to the entry centre (each axis)
    "height_range": (0.03, 0.06),  # m, peg tip above the housing top
    "grasp_offset_range": (-0.005, 0.005),  # m, peg shift along its axis in the grasp
}

# Success thresholds.
MAX_LATERAL = 0.01  # m, tip distance from the bore axis
MIN_DEPTH = 0.03  # m, tip depth along the bore axis below the entry centre
MIN_ALIGN = 0.99  # peg axis . bore axis (about 8.1 degrees)
MAX_AXIAL_SLIP = 0.01  # m, in-hand slip of the peg along its axis since the start


class InsertHoleEnv(VisuoTactileEnv):
    """Insert a held peg into a square hole whose tilt the camera cannot see (after UniVTAC's Insert Hole).

    ## Description
    The episode starts with a peg (a capsule: radius 8 mm, length 10 cm) already held between the
    gel pads, pointing down along the hand's -z, above a housing on the table. The housing is a
    level block (9 x 7 x 7 cm) with a dark 32 x 24 mm square on its top face. Inside it is a square
    bore (inner half width 10.5 mm, so 2.5 mm of clearance around the peg; walls from 10 mm to
    55 mm below the entry centre along the axis, closed at the bottom) whose axis is tilted about
    the world y axis (the pads' normal) by an angle ``tilt``, pivoting about the entry centre E,
    8 mm below the top face at the centre of the square. Level top plates (12 mm thick, with a
    31 x 23 mm opening), level lower plates and a flange around the bore's mouth close the housing,
    so that the only way down is the bore. All of it is hidden collision geometry (group 3): the
    camera sees the same housing whatever the tilt. The peg's tip must go into the bore, the peg be
    turned onto the bore's axis and pushed at least 3 cm deep without losing the grasp.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    15-d ``proprio``); nothing task-specific. The gripper command should stay closed (+1): a lower
    command loosens the grip, and below about +0.66 the gap servo's target is wider than the
    peg's 16 mm diameter and the peg drops.

    ## Starting state (uniform distributions)
    | variable | ``config.extra`` key | range | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | bore tilt about world y | ``tilt_range`` | ±30° (±0.5236 rad) | **no** | touch, see below |
    | housing x, y | ``fixture_x_range``, ``fixture_y_range`` | ±4 cm, ±3 cm | yes | camera |
    | hand x, y relative to E | ``hand_offset_range`` | ±3 cm each | yes | camera, proprio |
    | peg tip above the housing top | ``height_range`` | 3-6 cm | yes | camera, proprio |
    | peg shift along its axis in the grasp | ``grasp_offset_range`` | ±5 mm | partly (fingers occlude) | camera |

    Each key takes a (low, high) pair in the units above (m, rad); unknown keys are refused. The
    hand starts pointing straight down (identity quaternion, fingers closing along world y), the
    peg vertical with its centre 30 mm (± the grasp offset) below the tool centre point and the
    fingers closed on it (command +1: about 8 N per pad, 2.2 mm of gel indentation); the 100
    settle steps let the grip come to rest, so the peg's imprint (a band along each pad) is in the
    first observation.

    ## Hidden variable and the signal that reveals it
    The tilt is invisible in ``rgb``. Touch reveals it: lowered vertically through the opening, the
    peg's tip lands on the top edge of the bore wall that overhangs on the side the bore leans away
    from (for |tilt| above about 13°, some 18 mm below E; for smaller tilts it meets that wall's
    face deeper or, below about 8°, hardly at all within 2.5 cm). The wall pushes the tip sideways, which
    turns the peg in the hand about the pads' normal: the band imprinted on both pads rotates, by
    several degrees for large tilts (about 6-9° at 25-30° of tilt when the probe goes on until it is
    felt), with the opposite sign to the tilt (a positive tilt leans the bore towards -x, the tip is
    pushed towards -x). No rotation down to 2.5 cm tells that the bore is near vertical.

    ## Success
    All of, on the current state: the tip's distance from the bore axis < 1 cm; the tip's depth
    along the axis below E > 3 cm; peg axis · bore axis > 0.99 (within about 8.1°); the peg held,
    i.e. both pads touch it and it has slid less than 1 cm along its axis in the hand since the
    start (turning in the hand is allowed: it is the tactile signal).

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``, or
    when the simulation diverges (base).

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.99 * held * (0.3 * (1 - tanh(50 * lateral)) + 0.3 * clip((align - 0.8) / 0.19, 0, 1)
    + 0.4 * clip(depth / 0.03, 0, 1))``, 1.0 on success; ``lateral`` is the tip's distance from
    the bore axis (m), ``align`` = peg axis · bore axis, ``depth`` the tip's depth along the axis
    below E (m), ``held`` 1 while the peg is held as in the success criterion, else 0.

    ## Version history
    v0: initial release.
    """

    xml_file = "insert_hole.xml"
    settle_steps = 100

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config=config, render_mode=render_mode, **overrides)
        unknown = set(self.config.extra) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown config.extra keys for InsertHole: {sorted(unknown)}; known: {sorted(DEFAULTS)}")
        self._ranges = {k: tuple(float(v) for v in self.config.extra.get(k, d)) for k, d in DEFAULTS.items()}
        for key, (lo, hi) in self._ranges.items():
            if lo > hi:
                raise ValueError(f"config.extra[{key!r}] must be (low, high) with low <= high, got {(lo, hi)}")
        self._fixture_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "fixture")
        self._bore_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "bore")
        self._peg_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "peg")
        self._peg_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "peg")
        peg_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "peg")
        self._peg_qpos = self.model.jnt_qposadr[peg_joint]
        self._peg_qvel = self.model.jnt_dofadr[peg_joint]
        self._fixture_geoms = np.flatnonzero(
            np.isin(self.model.geom_bodyid, [self._fixture_body, self._bore_body]) & (self.model.geom_contype > 0)
        )
        self.tilt = 0.0
        self._grasp_ref = GRASP_FROM_CENTRE

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        rng, r = self.np_random, self._ranges
        # Draw order is fixed, so that two episodes with the same seed differ only in what changed.
        self.tilt = float(rng.uniform(*r["tilt_range"]))
        fixture_xy = np.array([rng.uniform(*r["fixture_x_range"]), rng.uniform(*r["fixture_y_range"])])
        offset = rng.uniform(*r["hand_offset_range"], size=2)
        height = float(rng.uniform(*r["height_range"]))
        grasp = float(rng.uniform(*r["grasp_offset_range"]))

        self.model.body_pos[self._fixture_body] = [fixture_xy[0], fixture_xy[1], 0.0]
        self.model.body_quat[self._bore_body] = [np.cos(self.tilt / 2.0), 0.0, np.sin(self.tilt / 2.0), 0.0]

        tip_z = HOUSING_TOP + height
        centre_below_tcp = GRASP_FROM_CENTRE - grasp
        hand_pos = np.array([*(fixture_xy + offset), tip_z + PEG_HALF_LENGTH + centre_below_tcp])
        self.set_hand_pose(hand_pos, np.array([1.0, 0.0, 0.0, 0.0]), gap=2.0 * PEG_RADIUS - 0.0016)
        self.data.ctrl[self._finger_act] = 0.0005  # closed (+1), as the first action will command
        q = self._peg_qpos
        self.data.qpos[q : q + 3] = hand_pos - [0.0, 0.0, centre_below_tcp]
        self.data.qpos[q + 3 : q + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[self._peg_qvel : self._peg_qvel + 6] = 0.0
        self._grasp_ref = centre_below_tcp

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self._grasp_ref = self._grasp_axial()  # the grasp after settling is the reference for slip
        return obs, info

    def _is_success(self) -> bool:
        s = self._measures()
        return bool(
            s["held"] and s["lateral"] < MAX_LATERAL and s["depth"] > MIN_DEPTH and s["align"] > MIN_ALIGN
        )

    def _dense_reward(self) -> float:
        s = self._measures()
        if not s["held"]:
            return 0.0
        shaped = (
            0.3 * (1.0 - np.tanh(50.0 * s["lateral"]))
            + 0.3 * np.clip((s["align"] - 0.8) / 0.19, 0.0, 1.0)
            + 0.4 * np.clip(s["depth"] / MIN_DEPTH, 0.0, 1.0)
        )
        return float(0.99 * shaped)

    def privileged_state(self) -> dict:
        s = self._measures()
        hand_rot = quat_to_mat(self.hand_quat)
        return {
            "tilt": np.array([self.tilt]),
            "entry_pos": self.entry_pos,
            "bore_axis": self.bore_axis,
            "peg_pos": self.data.xpos[self._peg_body].copy(),
            "peg_quat": self.data.xquat[self._peg_body].copy(),
            "peg_tip": self.peg_tip,
            "peg_axis": self.peg_axis,
            "peg_tip_in_hand": hand_rot.T @ (self.peg_tip - self.hand_pos),
            "peg_axis_in_hand": hand_rot.T @ self.peg_axis,
            "peg_housing_contact": np.array([float(self._touches(self._fixture_geoms))]),
            "lateral": np.array([s["lateral"]]),
            "depth": np.array([s["depth"]]),
            "align": np.array([s["align"]]),
            "held": np.array([float(s["held"])]),
        }

    # ----------------------------------------------------------------- geometry
    @property
    def entry_pos(self) -> np.ndarray:
        """The entry centre E (tilt pivot), world frame."""
        return self.data.xpos[self._bore_body].copy()

    @property
    def bore_axis(self) -> np.ndarray:
        """Unit vector along the bore, pointing into it (down)."""
        return -self.data.xmat[self._bore_body].reshape(3, 3)[:, 2]

    @property
    def peg_axis(self) -> np.ndarray:
        """Unit vector along the peg, from its centre towards its tip."""
        return -self.data.xmat[self._peg_body].reshape(3, 3)[:, 2]

    @property
    def peg_tip(self) -> np.ndarray:
        return self.data.xpos[self._peg_body] + PEG_HALF_LENGTH * self.peg_axis

    def _grasp_axial(self) -> float:
        """Distance along the peg axis from the peg's centre up to the tool centre point."""
        return float(np.dot(self.hand_pos - self.data.xpos[self._peg_body], -self.peg_axis))

    def _touches(self, geoms) -> bool:
        return not self.contact_partners({self._peg_geom}).isdisjoint(geoms)

    def _measures(self) -> dict:
        axis = self.bore_axis
        rel = self.peg_tip - self.entry_pos
        depth = float(rel @ axis)
        lateral = float(np.linalg.norm(rel - depth * axis))
        align = float(self.peg_axis @ axis)
        pads = all(self.pads_touching({self._peg_geom}))
        slip = abs(self._grasp_axial() - self._grasp_ref)
        return {"depth": depth, "lateral": lateral, "align": align, "held": pads and slip < MAX_AXIAL_SLIP}
