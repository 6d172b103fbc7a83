"""LiftBottle expert: grasp the visible centre, feel the lever arm while lifting, regrasp at the centre of mass."""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.rotations import rotvec_to_quat
from envs.tasks.lift_bottle import RADIUS, STRAIGHT_HALF

APPROACH_HEIGHT = 0.07  # m above the grasp point
SHIFT_HEIGHT = 0.03  # m above the grasp point while moving to a new grasp
FINAL_LIFT = 0.08  # m, the lift's target above the grasp point
CLOSE_STEPS = 5  # steps of closing before the lift (the last one gives the reference imprint)
PROBE_STEPS = 6  # steps into the lift at which the imprint is read
SET_DOWN_STEPS = 5
RELEASE_STEPS = 4
# Perception (indentation maps). Re-tune when the sensor's material model lands.
CONTACT_MM = 0.05  # indentation (mm) that counts as contact in a pixel
MIN_BAND_COLUMNS = 4  # columns with contact needed to fit the band's orientation
MIN_SLIDE_MM = 0.05  # smallest slide of the band towards the tip that counts as "felt the weight"
LEVER_PER_RATIO = 0.0056  # m of lever arm per (deg of imprint rotation / mm of slide), measured
LEVER_TOL = 0.003  # m, a felt lever arm below this is left as it is
MAX_REGRASPS = 2
LAST_REGRASP_STEP = 62  # no regrasp after this step: not enough time left to lift and hold
GRASP_LIMIT = STRAIGHT_HALF - 0.008  # m, grasps stay on the straight part, fingers and all


def imprint(depth: np.ndarray, pad_cols_mm: float, pad_rows_mm: float):
    """(angle in deg, row of the centre in mm) of the band a cylinder imprints across a pad, or
    ``None`` if the pad feels too little. The angle is the band's slope in (column, row), mm:
    positive when its row grows with the column."""
    h, w = depth.shape
    d = np.where(depth > CONTACT_MM, depth, 0.0)
    weight = d.sum(axis=0)  # (w,)
    cols = np.flatnonzero(weight > 0)
    if cols.size < MIN_BAND_COLUMNS:
        return None
    centre_row = (d * np.arange(h)[:, None]).sum(axis=0)[cols] / weight[cols]  # px
    x = (cols + 0.5) * (pad_cols_mm / w)
    y = (centre_row + 0.5) * (pad_rows_mm / h)
    slope, icpt = np.polyfit(x, y, 1, w=weight[cols])
    return float(np.degrees(np.arctan(slope))), float(slope * 0.5 * pad_cols_mm + icpt)


class LiftBottleExpert(ScriptedExpert):
    """Approach above the bottle's visible centre, descend, close, lift. ``PROBE_STEPS`` into the
    lift, read the imprints: the band's rotation since closing (the gravity torque's doing) over
    its slide towards the fingertips (the weight's doing) is proportional to the lever arm, the
    signed distance from the centre of mass to the grasp. If it exceeds ``LEVER_TOL``: set the
    bottle down, release, move along the axis by minus that lever arm, and grasp again (at most
    ``MAX_REGRASPS`` times, and not after step ``LAST_REGRASP_STEP``); else keep lifting and hold.

    Simulator state read: the bottle's visible centre and axis, once at reset. Touch: the
    indentation maps of the observation only. ``touch=False`` (and, the same way, a full expert
    that feels nothing) never regrasps: it lifts at the visible centre, the best grasp when the
    centre of mass is unknown.
    """

    APPROACH, DESCEND, CLOSE, LIFT, SET_DOWN, RELEASE, SHIFT = range(7)

    def _plan(self) -> None:
        state = self.env.privileged_state()
        self.axis = np.array(state["bottle_axis"], dtype=np.float64)
        self.centre = np.array(state["bottle_centre"], dtype=np.float64)
        self.quat = rotvec_to_quat(np.array([0.0, 0.0, np.arctan2(self.axis[1], self.axis[0])]))
        self.along = 0.0  # grasp position along the axis, from the visible centre, m
        self.regrasps = 0
        self.reference = None
        self.felt_lever = None  # the last lever arm felt (m), for diagnostics
        pad = self.env.model.geom_size[self.env._pads["left"].geom_id]
        self.pad_mm = (2000.0 * float(pad[0]), 2000.0 * float(pad[2]))  # (across = cols, along = rows)

    @property
    def grasp(self) -> np.ndarray:
        p = self.centre + self.along * self.axis
        return np.array([p[0], p[1], RADIUS])

    def _feel(self, obs):
        """Mean (angle, row) of the imprints on the pads that feel one, or None."""
        reads = [imprint(obs[f"tactile_depth_{s}"], *self.pad_mm) for s in ("left", "right")]
        reads = [r for r in reads if r is not None]
        if not reads:
            return None
        return np.mean(reads, axis=0)

    def _lever(self, obs):
        """Lever arm (m, + when the grasp is on the base's side of the centre of mass) felt since
        the reference imprint, or None if nothing was felt."""
        now = self._feel(obs)
        if now is None or self.reference is None:
            return None
        rotation = now[0] - self.reference[0]
        slide = self.reference[1] - now[1]  # towards the tip (row 0)
        if slide < MIN_SLIDE_MM:
            return None
        return LEVER_PER_RATIO * rotation / slide

    def act(self, obs) -> np.ndarray:
        grasp = self.grasp
        if self.phase == self.APPROACH:
            above = grasp + [0.0, 0.0, APPROACH_HEIGHT]
            if self.at(above, self.quat, tol=0.01, rot_tol=0.05):
                self.next_phase()
            return self.servo(above, self.quat, -1.0)
        if self.phase == self.DESCEND:
            if self.at(grasp, tol=0.004):
                self.next_phase()
            return self.servo(grasp, self.quat, -1.0)
        if self.phase == self.CLOSE:
            if self.phase_steps >= CLOSE_STEPS:
                self.reference = self._feel(obs) if self.touch else None
                self.next_phase()
            return self.servo(grasp, self.quat, 1.0)
        if self.phase == self.LIFT:
            if self.touch and self.phase_steps == PROBE_STEPS:
                self.felt_lever = self._lever(obs)
                if (
                    self.felt_lever is not None
                    and abs(self.felt_lever) > LEVER_TOL
                    and self.regrasps < MAX_REGRASPS
                    and self.t <= LAST_REGRASP_STEP
                ):
                    self.along = float(np.clip(self.along - self.felt_lever, -GRASP_LIMIT, GRASP_LIMIT))
                    self.regrasps += 1
                    self.phase = self.SET_DOWN
                    self._phase_start = self.t
                    return self.servo(self._set_down_at, self.quat, 1.0)
            self._set_down_at = grasp
            return self.servo(grasp + [0.0, 0.0, FINAL_LIFT], self.quat, 1.0)
        if self.phase == self.SET_DOWN:
            if self.phase_steps >= SET_DOWN_STEPS:
                self.next_phase()
            return self.servo(self._set_down_at, self.quat, 1.0)
        if self.phase == self.RELEASE:
            if self.phase_steps >= RELEASE_STEPS:
                self.next_phase()
            return self.servo(self._set_down_at, self.quat, -1.0)
        # SHIFT: up and over the new grasp, then descend again.
        over = grasp + [0.0, 0.0, SHIFT_HEIGHT]
        if self.at(over, tol=0.006):
            self.phase = self.DESCEND
            self._phase_start = self.t
        return self.servo(over, self.quat, -1.0)
