"""LiftBottle expert: grasp the visible centre, feel the lever arm while lifting, regrasp at the centre of mass."""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.rotations import rotvec_to_quat
from envs.tasks.lift_bottle import RADIUS, STRAIGHT_HALF

APPROACH_HEIGHT = 0.07  # m above the grasp point
SHIFT_HEIGHT = 0.01  # m above the grasp point while moving to a new grasp (the open fingers straddle the bottle)
PROBE_LIFT = 0.02  # m, the probe's lift above the grasp point (the bottle clear of the table)
FINAL_LIFT = 0.08  # m, the lift's target above the grasp point
MAX_GRIP_STEPS = 8  # longest wait for the fingers to stop when closing or opening (they stop within 3)
PROBE_FROM = 3  # first step of the probe whose imprint enters the lever-arm fit
PROBE_STEPS = 9  # step of the probe at which the lever arm is decided
EARLY_STEPS = 6  # ... or already at this step if the lever arm felt is clearly too long
EARLY_LEVER = 0.012  # m, "clearly too long": the next probe refines it anyway
SET_DOWN_MAX_STEPS = 12
SET_DOWN_SPEED = 0.3  # of the step limit: a tilted bottle's low end meets the table gently
TOUCHDOWN_DEG = 0.5  # in-hand rotation turned back (deg) that means the bottle met the table
TOUCHDOWN_MM = 0.1  # slide turned back (mm) that means the same
# Perception. Re-tune when the sensor's material model changes.
CONTACT_MM = 0.05  # indentation (mm) that counts as contact in a pixel
MIN_BAND_COLUMNS = 4  # columns with contact needed to fit the band's orientation
MIN_CONTACT_PIXELS = 10  # contact pixels needed to read a pad's shear field
MIN_SLIDE_MM = 0.1  # smallest slide of the bottle towards the tip over the fit that counts as "felt the weight"
SHEAR_TRUST_MM = 1.2  # mm; above this the gel nears its stick limit (1.5 mm) and slips: use the imprint
LEVER_PER_RATIO_SHEAR = 0.0054  # m of lever arm per (deg of shear-field rotation / mm of shear slide), measured
LEVER_PER_RATIO_IMPRINT = 0.0060  # m of lever arm per (deg of imprint rotation / mm of imprint slide), measured
LEVER_TOL = 0.004  # m, a felt lever arm below this is left as it is (creep < 3° over lift and hold)
MAX_REGRASPS = 2
LAST_REGRASP_STEP = 77  # no regrasp after this step: not enough time left to lift and hold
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


def shear_twist(depth: np.ndarray, shear: np.ndarray, pad_cols_mm: float):
    """(rotation in deg, slide towards the tip in mm, largest displacement in mm) of a pad's shear
    field inside the contact, or ``None`` if the pad feels too little. The rotation is the slope of
    the displacement towards the palm along the columns (positive: the object turned the way that
    raises its +column end), the slide minus its mean."""
    inside = depth > CONTACT_MM
    if inside.sum() < MIN_CONTACT_PIXELS:
        return None
    w = depth.shape[1]
    x = np.broadcast_to((np.arange(w) + 0.5) * (pad_cols_mm / w), depth.shape)[inside]
    up = shear[..., 1][inside]  # towards the palm, mm
    if np.ptp(x) == 0.0:
        return None
    slope = np.polyfit(x, up, 1)[0]
    return float(np.degrees(np.arctan(slope))), float(-up.mean()), float(np.abs(shear[inside]).max())


class LiftBottleExpert(ScriptedExpert):
    """Approach above the bottle's visible centre, descend, close, lift 2 cm and hold there (the
    probe), reading touch each step; then either lift on and hold, or set down and regrasp.

    Perception (touch from the observation only). Held off its centre of mass, the bottle turns in
    the grasp at a rate proportional to the gravity torque ``m g s`` and slides towards the
    fingertips at a rate proportional to its weight ``m g``; the ratio of the two is the lever arm
    ``s``, whatever the (hidden) mass. The expert fits the rotation against the slide over the
    probe's steps ``PROBE_FROM``-``PROBE_STEPS`` (a line fit, so that the jolt of the lift's first
    steps cancels) and scales the slope by a measured factor:
    - from the shear fields (``tactile_shear_*``: the slope of the displacement towards the palm
      along the pad's columns is the rotation, its mean the slide), while the gel sticks (peak
      displacement below ``SHEAR_TRUST_MM``);
    - else from the imprints in the indentation maps (``imprint``: the band's angle and row since
      the grasp closed).
    If the felt lever arm exceeds ``LEVER_TOL`` (or ``EARLY_LEVER`` already at ``EARLY_STEPS``):
    set the bottle down slowly, letting go as soon as it is felt to meet the table (its in-hand
    rotation or slide turns back: pressing a tilted bottle flat would shove it, and the hand, along
    its axis), move along the axis by minus the lever arm and grasp again (a search: at most
    ``MAX_REGRASPS`` times, and not after step ``LAST_REGRASP_STEP``, so that the lift and the
    1 s hold fit in the episode); else lift on.

    Simulator state read: the bottle's visible centre and axis, once at reset (``_plan``), and the
    pads' size (sensor geometry). ``touch=False`` never reads a ``tactile_*`` key and lifts at once
    at the visible centre, the best grasp when the centre of mass is unknown; a full expert that
    feels no imprint when its grasp closes (e.g. fed ``envs.blank_touch``) does exactly the same.
    """

    APPROACH, DESCEND, CLOSE, PROBE, LIFT, SET_DOWN, RELEASE, SHIFT = range(8)

    def _plan(self) -> None:
        state = self.env.privileged_state()
        self.axis = np.array(state["bottle_axis"], dtype=np.float64)
        self.centre = np.array(state["bottle_centre"], dtype=np.float64)
        self.quat = rotvec_to_quat(np.array([0.0, 0.0, np.arctan2(self.axis[1], self.axis[0])]))
        self.along = 0.0  # grasp position along the axis, from the visible centre, m
        self.regrasps = 0
        self.reference = None
        self.samples = []
        self.shear_samples = []
        self.felt_lever = None  # the last lever arm felt (m), for diagnostics
        self._hung = None  # largest (rotation, slide) in the grasp while setting down
        self._set_down_at = self.grasp
        self.target_at_release = self.grasp
        pad = self.env.model.geom_size[self.env.pads["left"].geom_id]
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

    def _record(self, obs) -> None:
        """Add this step's readings to the probe's samples: the imprint's (rotation, slide) since
        the reference, and, where the sensor gives one, the shear field's (rotation, slide, peak)."""
        now = self._feel(obs)
        if now is not None and self.reference is not None:
            # rotation (deg) and slide towards the tip (row 0, mm) since the grasp closed
            self.samples.append((now[0] - self.reference[0], self.reference[1] - now[1]))
        reads = [
            shear_twist(obs[f"tactile_depth_{s}"], obs[f"tactile_shear_{s}"], self.pad_mm[0])
            for s in ("left", "right")
            if f"tactile_shear_{s}" in obs
        ]
        reads = [r for r in reads if r is not None]
        if reads:
            self.shear_samples.append(np.mean(reads, axis=0))

    def _pose_in_hand(self, obs):
        """(rotation in deg, slide towards the tip in mm) of the bottle in the grasp now: from the
        shear fields if the sensor gives them, else from the imprints since the reference; or None."""
        reads = [
            shear_twist(obs[f"tactile_depth_{s}"], obs[f"tactile_shear_{s}"], self.pad_mm[0])
            for s in ("left", "right")
            if f"tactile_shear_{s}" in obs
        ]
        reads = [r[:2] for r in reads if r is not None]
        if reads:
            return np.mean(reads, axis=0)
        now = self._feel(obs)
        if now is None or self.reference is None:
            return None
        return np.array([now[0] - self.reference[0], self.reference[1] - now[1]])

    def _touched_down(self, obs) -> bool:
        """Whether the bottle, lowered in the grasp, has met the table: its in-hand rotation and
        slide, which grew while it hung, turn back (the table pushes its low end up)."""
        pose = self._pose_in_hand(obs)
        if pose is None:
            return False
        if self._hung is None:
            self._hung = pose.copy()
        sign = 1.0 if self._hung[0] >= 0 else -1.0
        self._hung = np.maximum(self._hung * [sign, 1.0], pose * [sign, 1.0]) * [sign, 1.0]
        back = sign * (self._hung[0] - pose[0])
        return bool(back > TOUCHDOWN_DEG or self._hung[1] - pose[1] > TOUCHDOWN_MM)

    def _lever(self):
        """Lever arm (m, + when the grasp is on the base's side of the centre of mass): the slope
        of the rotation against the slide over the probe (a line fit, so that the jolt of the lift's
        first steps cancels) times the calibrated factor. From the shear field while the gel sticks,
        else from the imprint; None if nothing was felt."""
        if len(self.shear_samples) >= 3:
            rotation, slide, peak = np.array(self.shear_samples).T
            if np.ptp(slide) >= MIN_SLIDE_MM and peak.max() < SHEAR_TRUST_MM:
                return LEVER_PER_RATIO_SHEAR * float(np.polyfit(slide, rotation, 1)[0])
        if len(self.samples) >= 3:
            rotation, slide = np.array(self.samples).T
            if np.ptp(slide) >= MIN_SLIDE_MM:
                return LEVER_PER_RATIO_IMPRINT * float(np.polyfit(slide, rotation, 1)[0])
        return None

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
            # Lift once the fingers have stopped on the bottle (that step gives the reference imprint).
            if self.fingers_settled() or self.phase_steps >= MAX_GRIP_STEPS:
                self.reference = self._feel(obs) if self.touch else None
                self.samples = []
                self.shear_samples = []
                # Touch-blind, or feeling no imprint at all: nothing to probe with, so lift at once
                # on the prior, as the touch-blind expert does.
                self.phase = self.PROBE if self.reference is not None else self.LIFT
                self._phase_start = self.t
                return self.act(obs)
            return self.servo(grasp, self.quat, 1.0)
        if self.phase == self.PROBE:
            if self.phase_steps >= PROBE_FROM:
                self._record(obs)
            early = self.phase_steps >= EARLY_STEPS and abs(self._lever() or 0.0) > EARLY_LEVER
            if self.phase_steps >= PROBE_STEPS or early:
                self.felt_lever = self._lever()
                self._set_down_at = grasp
                if (
                    self.felt_lever is not None
                    and abs(self.felt_lever) > LEVER_TOL
                    and self.regrasps < MAX_REGRASPS
                    and self.t <= LAST_REGRASP_STEP
                ):
                    self.along = float(np.clip(self.along - self.felt_lever, -GRASP_LIMIT, GRASP_LIMIT))
                    self.regrasps += 1
                    self.phase = self.SET_DOWN
                    self._hung = None
                else:
                    self.phase = self.LIFT
                self._phase_start = self.t
                return self.act(obs)
            return self.servo(grasp + [0.0, 0.0, PROBE_LIFT], self.quat, 1.0)
        if self.phase == self.LIFT:
            return self.servo(grasp + [0.0, 0.0, FINAL_LIFT], self.quat, 1.0)
        if self.phase == self.SET_DOWN:
            # Let go once the bottle meets the table (felt), rather than pressing a tilted bottle
            # flat against the grasp; at the grasp height in any case.
            if (
                self._touched_down(obs)
                or self.at(self._set_down_at, tol=0.003)
                or self.phase_steps >= SET_DOWN_MAX_STEPS
            ):
                self.target_at_release = self.env.target_pos  # stop there: no pressing on
                self.next_phase()
                return self.act(obs)
            return self.servo(self._set_down_at, self.quat, 1.0, max_speed=SET_DOWN_SPEED)
        if self.phase == self.RELEASE:
            if self.fingers_settled() or self.phase_steps >= MAX_GRIP_STEPS:
                self.next_phase()
                return self.act(obs)
            return self.servo(self.target_at_release, self.quat, -1.0)
        # SHIFT: up and over the new grasp, then descend again.
        over = grasp + [0.0, 0.0, SHIFT_HEIGHT]
        if self.at(over, tol=0.006):
            self.phase = self.DESCEND
            self._phase_start = self.t
        return self.servo(over, self.quat, -1.0)
