"""Scripted expert of Insert Hole: probe the entry vertically, then turn the peg onto the bore's axis.

The expert knows the tilt (privileged) but behaves like one that finds it by touch. Phases:

0. bring the peg, kept vertical, 15 mm above the housing's top face over the entry centre E;
1. probe: lower it *vertically* (4 mm per step, the hand's orientation held) until the peg has
   turned 4° in the hand (what the imprint shows: for |tilt| above about 13° the tip lands on the
   overhanging wall's top edge some 18 mm below E and is pushed towards the bore's lean), or it
   stalls against the housing (the hand stops following), or its tip is 24 mm below E (no such
   contact: the bore is near vertical);
2. turn the peg about its tip onto the bore's axis (at most 0.07 rad per step), the tip brought
   onto the axis at its current depth;
3. push it in along the axis towards 42 mm deep (success at 30 mm ends the episode).

Nothing before phase 2 depends on the tilt, except when the probe stops, which depends only on
what is felt. So the tilt is revealed by touch (or by the absence of contact) before the behaviour
depends on it. Every hand target is computed from the peg's pose in the hand measured at the
current step (the turn is made about the measured tip, translation and turn limited per step so
that the tip follows the intended path), so a grasp that has turned or slid is accounted for.
"""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.rotations import quat_mul, quat_to_mat, rotvec_to_quat
from envs.tasks.insert_hole import ENTRY_BELOW_TOP

DOWN = np.array([0.0, 0.0, -1.0])


def _rotation_between(a: np.ndarray, b: np.ndarray, max_angle: float) -> np.ndarray:
    """Rotation vector of the shortest rotation taking unit vector a to b, at most max_angle rad."""
    cross = np.cross(a, b)
    sin, cos = np.linalg.norm(cross), float(np.dot(a, b))
    angle = float(np.arctan2(sin, cos))
    if sin < 1e-9:
        return np.zeros(3)
    return cross / sin * min(angle, max_angle)


class InsertHoleExpert(ScriptedExpert):
    """Phases: 0 above the entry, 1 probe down vertically, 2 turn onto the bore axis, 3 push in."""

    approach_height = 0.015  # m, tip above the housing top before the probe
    probe_depth = 0.024  # m, deepest probe (tip below the entry centre E)
    probe_speed = 0.4  # action units (4 mm / step)
    felt_turn = np.radians(4.0)  # the probe stops once the peg has turned this much in the hand
    insert_depth = 0.042  # m, tip depth along the bore aimed at
    max_turn = 0.07  # rad per step while turning about the tip

    @staticmethod
    def in_hand_angle(state: dict) -> float:
        """Rotation (rad) of the peg in the hand about the pads' normal (hand y), 0 as grasped."""
        axis = state["peg_axis_in_hand"]
        return float(np.arctan2(axis[0], -axis[2]))

    def _target(self, tip_goal, axis_goal, speed: float, max_turn: float) -> tuple[np.ndarray, np.ndarray]:
        """Hand pose that moves the peg tip towards tip_goal (at most speed cm) while turning the
        peg axis towards axis_goal (at most max_turn rad) about the tip, from the measured peg pose."""
        s = self.env.privileged_state()
        tip, axis = s["peg_tip"], s["peg_axis"]
        rotvec = _rotation_between(axis, axis_goal, max_turn)
        step = np.asarray(tip_goal) - tip
        limit = speed * self.env.config.max_translation
        if np.linalg.norm(step) > limit:
            step *= limit / np.linalg.norm(step)
        rot = quat_to_mat(rotvec_to_quat(rotvec))
        hand_pos = tip + step + rot @ (self.env.hand_pos - tip)
        hand_quat = quat_mul(rotvec_to_quat(rotvec), self.env.hand_quat)
        return hand_pos, hand_quat

    def _plan(self) -> None:
        self._angle_at_probe = 0.0
        self._last_tip_z = np.inf

    def act(self, obs) -> np.ndarray:
        s = self.env.privileged_state()
        entry, bore = s["entry_pos"], s["bore_axis"]
        tip, axis = s["peg_tip"], s["peg_axis"]

        if self.phase == 0:  # above the entry, peg vertical
            goal = entry + [0.0, 0.0, ENTRY_BELOW_TOP + self.approach_height]
            pos, quat = self._target(goal, DOWN, 0.8, 0.03)
            if np.linalg.norm(goal - tip) < 0.003 and axis @ DOWN > np.cos(0.03) or self.phase_steps > 30:
                self._angle_at_probe = self.in_hand_angle(s)
                self._last_tip_z = tip[2]
                self.next_phase()
            return self.servo(pos, quat, 1.0, max_speed=1.5)

        if self.phase == 1:  # probe: straight down until the peg turns in the hand (or is deep enough)
            goal = np.array([entry[0], entry[1], entry[2] - self.probe_depth])
            pos, quat = self._target(goal, DOWN, self.probe_speed, 0.0)
            turned = abs(self.in_hand_angle(s) - self._angle_at_probe) > self.felt_turn
            stalled = s["peg_housing_contact"][0] > 0 and self._last_tip_z - tip[2] < 0.001
            self._last_tip_z = tip[2]
            deep = tip[2] < goal[2] + 0.001
            if turned or stalled or deep or self.phase_steps > 25:
                self.next_phase()
            return self.servo(pos, quat, 1.0, max_speed=1.5)

        depth = float((tip - entry) @ bore)
        if self.phase == 2:  # turn about the tip onto the bore axis, tip brought onto the axis
            goal = entry + max(depth, 0.006) * bore
            pos, quat = self._target(goal, bore, 0.3, self.max_turn)
            lateral = np.linalg.norm((tip - entry) - depth * bore)
            if (axis @ bore > np.cos(0.03) and lateral < 0.0015) or self.phase_steps > 20:
                self.next_phase()
            return self.servo(pos, quat, 1.0, max_speed=1.5)

        # phase 3: push in along the bore axis
        goal = entry + self.insert_depth * bore
        pos, quat = self._target(goal, bore, 0.5, self.max_turn)
        return self.servo(pos, quat, 1.0, max_speed=1.5)
