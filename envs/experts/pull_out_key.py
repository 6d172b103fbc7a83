"""Scripted expert of PullOutKey: pinch the bow, turn until the key stops, over-turn, pull up."""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.tasks.pull_out_key import yaw_quat

#: Turning speed, rad per step (the hand's target yaw runs ahead of the key by this much a step).
TURN_RATE = 0.06
#: Steps of turning on after the key has stopped, so that the twist of the bow between the pads
#: (the tactile sign of the stop) shows in the observations before the expert pulls.
OVERTURN_STEPS = 3
#: Twist (hand yaw - key yaw, rad) that counts as having felt the stop.
FELT_TWIST = 0.08
#: Consecutive steps of that twist needed (a single step of it can be noise in the hand's motion).
FELT_STEPS = 2
#: Pulling speed, in units of the translation step.
PULL_SPEED = 0.8
#: Twist the hand is driven to while over-turning, rad (about 6 deg: the bow tilts between the pads).
OVERTURN_TWIST = 0.1


def hand_yaw(quat: np.ndarray) -> float:
    """Yaw of the hand's x axis in the world (the hand points down, roughly)."""
    w, x, y, z = quat
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


class PullOutKeyExpert(ScriptedExpert):
    """Phases: 0 above the bow, 1 down around it, 2 close, 3 turn, 4 over-turn, 5 pull.

    It behaves like an agent that feels the stop rather than knowing it: it never reads the stop
    angle. It turns at a constant rate until the key has stopped turning while the hand turned on,
    i.e. until the bow is twisted between the pads by more than ``FELT_TWIST`` for ``FELT_STEPS``
    steps (the imprint moves to the pads' edges, see the task docstring); presses on against the
    stop for ``OVERTURN_STEPS`` steps so that the resistance is in the observation history; then
    pulls straight up while holding the key against the stop. If the key does not come up (a stop
    felt too early, as noise can fake), it lets go, grasps again and turns on.

    Privileged state it reads: the bow's pose (position, world yaw), the key's lift and which pads
    touch the bow; the twist is the hand's yaw minus the bow's.
    """

    def _plan(self) -> None:
        self._turn_target = 0.0
        self._felt = 0

    def act(self, obs) -> np.ndarray:
        s = self.env.privileged_state()
        bow = s["bow_pos"]
        key_yaw = float(s["key_yaw"][0])
        grip_quat = yaw_quat(key_yaw)

        if self.phase == 0:  # above the bow, aligned with it, open
            target = bow + np.array([0.0, 0.0, 0.05])
            if self.at(target, grip_quat, tol=0.008, rot_tol=0.06):
                self.next_phase()
            return self.servo(target, grip_quat, -1.0)
        if self.phase == 1:  # down so that the pads straddle the bow
            if self.at(bow, grip_quat, tol=0.003, rot_tol=0.04) or self.phase_steps >= 25:
                self.next_phase()
            return self.servo(bow, grip_quat, -1.0, max_speed=0.7)
        if self.phase == 2:  # close on the bow
            if (self.phase_steps >= 5 and all(s["bow_contacts"])) or self.phase_steps >= 12:
                self.next_phase()
                self._turn_target = hand_yaw(self.env.hand_quat)
            return self.servo(bow, grip_quat, 1.0)
        if self.phase == 3:  # turn at a constant rate until the key stops turning and the bow twists
            self._turn_target += TURN_RATE
            twist = wrap(hand_yaw(self.env.hand_quat) - key_yaw)
            self._felt = self._felt + 1 if twist > FELT_TWIST else 0
            if self._felt >= FELT_STEPS:
                self.next_phase()
            return self.servo(bow, yaw_quat(self._turn_target), 1.0)
        if self.phase == 4:  # press on against the stop for a few steps, the bow twisted between the pads
            if self.phase_steps >= OVERTURN_STEPS:
                self.next_phase()
            return self.servo(bow, yaw_quat(key_yaw + OVERTURN_TWIST), 1.0)
        # phase 5: pull straight up at PULL_SPEED, keeping a slight turn against the stop. The target
        # is only one step ahead in z so that the lateral correction is not scaled away: the hand
        # must stay centred on the bow, because each finger can close only to the centre line.
        if self.phase_steps >= 5 and float(s["key_lift"][0]) < 0.003:  # blocked: the stop was not there
            self.phase, self._phase_start, self._felt = 0, self.t, 0
            return self.servo(bow + np.array([0.0, 0.0, 0.05]), grip_quat, -1.0)
        target = np.array([bow[0], bow[1], self.env.hand_pos[2] + PULL_SPEED * self.env.config.max_translation])
        return self.servo(target, yaw_quat(key_yaw + 0.03), 1.0)
