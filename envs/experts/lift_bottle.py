"""LiftBottle expert: grasp the middle, feel whether the bottle pivots, regrasp at the centre of mass."""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.rotations import rotvec_to_quat
from envs.tasks.lift_bottle import RADIUS

APPROACH_HEIGHT = 0.07  # m above the grasp point
PROBE_LIFT = 0.015  # m, the short lift that reveals an off-centre grasp
PIVOT_DEG = 2.0  # in-hand rotation (what the imprint shows) that triggers a regrasp
FINAL_LIFT = 0.08  # m


class LiftBottleExpert(ScriptedExpert):
    """Phases: approach above the bottle's middle, descend, close, probe-lift 1.5 cm; if the bottle
    pivots in the grasp by more than 2° (the rotation of its imprint on the pads) set it down,
    release and regrasp above its centre of mass; then lift 8 cm.

    The decision to regrasp rests only on the pivot that touch reveals; the privileged centre of
    mass gives where to regrasp (a learner reads the direction from the imprint's rotation).
    """

    APPROACH, DESCEND, CLOSE, PROBE, SET_DOWN, RELEASE, SHIFT, LIFT = range(8)

    def _plan(self) -> None:
        state = self.env.privileged_state()
        axis = state["bottle_axis"]
        self.quat = rotvec_to_quat(np.array([0.0, 0.0, np.arctan2(axis[1], axis[0])]))
        self.grasp = np.array([*state["bottle_centre"][:2], RADIUS])
        self.regrasped = False

    def act(self, obs) -> np.ndarray:
        above = self.grasp + [0.0, 0.0, APPROACH_HEIGHT]
        if self.phase == self.APPROACH:
            if self.at(above, self.quat, tol=0.01, rot_tol=0.05):
                self.next_phase()
            return self.servo(above, self.quat, -1.0)
        if self.phase == self.DESCEND:
            if self.at(self.grasp, tol=0.004):
                self.next_phase()
            return self.servo(self.grasp, self.quat, -1.0)
        if self.phase == self.CLOSE:
            if self.phase_steps >= 5:
                self.next_phase()
            return self.servo(self.grasp, self.quat, 1.0)
        if self.phase == self.PROBE:
            if self.phase_steps >= 8:
                pivot = self.env.privileged_state()["tilt_deg"]
                if pivot > PIVOT_DEG and not self.regrasped:
                    self.next_phase()
                else:
                    self.phase = self.LIFT - 1
                    self.next_phase()
            return self.servo(self.grasp + [0.0, 0.0, PROBE_LIFT], self.quat, 1.0, max_speed=0.5)
        if self.phase == self.SET_DOWN:
            if self.phase_steps >= 4:
                self.next_phase()
            return self.servo(self.grasp, self.quat, 1.0, max_speed=0.5)
        if self.phase == self.RELEASE:
            if self.phase_steps >= 4:
                state = self.env.privileged_state()
                self.grasp = np.array([*state["com"][:2], RADIUS])
                self.regrasped = True
                self.next_phase()
            return self.servo(self.env.hand_pos, self.quat, -1.0)
        if self.phase == self.SHIFT:
            over = self.grasp + [0.0, 0.0, 0.03]
            if self.at(over, tol=0.005):
                self.phase = self.DESCEND - 1
                self.next_phase()
            return self.servo(over, self.quat, -1.0)
        return self.servo(self.grasp + [0.0, 0.0, FINAL_LIFT], self.quat, 1.0, max_speed=0.6)
