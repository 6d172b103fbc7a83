"""InsertHDMI expert: turn the plug upright, touch down at the nominal slot, correct by feel, push in."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.experts.base import ScriptedExpert
from envs.tasks.insert_hdmi import DEPTH_SUCCESS, SOCKET_NOMINAL, SOCKET_TOP

HOVER = 0.008  # m, the tip's height above the top face before the descent
PRESS = 0.003  # m, how far below the point of contact the feel phase aims (a firm press, about 10 N)
LIFT = 0.002  # m, the tip's height above the top face while it slides over to the slot
TOUCH_SPEED = 0.15  # action units (1.5 mm a step) for the last 4 mm above the top face
FEEL_STEPS = 2  # steps spent pressing at the point of contact before correcting
ALIGN_TOL = 0.0015  # m, horizontal error of the tip that starts the push
INSERT_DEPTH = DEPTH_SUCCESS + 0.007  # m below the top face: the push aims a little past success
STUCK_STEPS = 5  # steps of the push without 0.5 mm of progress that make the expert pull back
RETRACT_HEIGHT = 0.004  # m, the tip's height above the top face after pulling back


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat).reshape(-1))
    return quat


class InsertHDMIExpert(ScriptedExpert):
    """Phases:

    1. ALIGN: turn the hand so that the plug stands upright (undoing the grasp angle, which a
       learner reads from the imprint's rotation at step 0) and bring the tip 8 mm above the
       socket's NOMINAL slot axis (0, 0.02) m, not the true one.
    2. TOUCH: go straight down (3 mm a step, 1.5 mm in the last 4 mm above the top face) until the
       plug touches the socket; with the ±5 mm offset the tip lands on the top face or the chamfer
       (if it slips into the slot without touching, go to 5).
    3. FEEL: press 3 mm below the point of contact (about 10 N) for 2 steps, so that the
       demonstration shows the contact imprint (shifted towards the side of the offset) before
       the correction that depends on it.
    4. CORRECT: lift the tip to 2 mm above the top face (if it is not already in the slot) and move
       it over the TRUE slot axis (privileged), within 1.5 mm.
    5. INSERT: push down towards 22 mm below the top face (4 mm a step at most), keeping the plug
       upright; after 5 steps without 0.5 mm of progress go to 6.
    6. RETRACT: pull the tip back to 4 mm above the top face, then go to 4.

    Every hand target is computed from the plug's pose in the hand at the current step (it turns
    and slips a little in the grasp on contact): the hand pose that puts the plug upright, its x
    along world x, with its tip at the target point. The gripper stays closed throughout.
    """

    ALIGN, TOUCH, FEEL, CORRECT, INSERT, RETRACT = range(6)

    def _plan(self) -> None:
        state = self.env.privileged_state()
        self.slot = state["slot_top"].copy()  # true slot axis at the top face (used from CORRECT on)
        self.nominal = np.array([*SOCKET_NOMINAL, SOCKET_TOP])
        self.contact_tip = None
        self.stuck = 0
        self.best_depth = -np.inf

    def hand_target(self, tip_target: np.ndarray):
        """Hand position and quaternion that put the plug upright with its tip at ``tip_target``."""
        state = self.env.privileged_state()
        rot_hp = state["plug_rot_in_hand"]  # plug frame -> hand frame, now
        # Upright plug with its x along world x (the slot's long side): plug rotation = identity,
        # so the hand's rotation is rot_hp^T. This undoes the grasp angle (about the hand's y) and
        # any turn the plug has taken in the grasp since (about x, rolling on the gel).
        rot_wh = rot_hp.T
        pos = tip_target - rot_wh @ state["tip_in_hand"]
        return pos, mat_to_quat(rot_wh)

    def goto(self, phase: int) -> None:
        self.phase = phase - 1
        self.next_phase()
        if phase == self.INSERT:
            self.stuck, self.best_depth = 0, -np.inf

    def act(self, obs) -> np.ndarray:
        state = self.env.privileged_state()
        tip = state["plug_tip"]
        for _ in range(6):  # a phase either acts or hands over to the next one, this same step
            action = self.act_phase(state, tip)
            if action is not None:
                return action
        raise RuntimeError("InsertHDMIExpert: phases kept handing over")

    def act_phase(self, state: dict, tip: np.ndarray):
        if self.phase == self.ALIGN:
            target = self.nominal + [0.0, 0.0, HOVER]
            if np.linalg.norm(tip - target) < 0.002 and state["tilt"] < 0.03:
                return self.goto(self.TOUCH)
            return self.servo(*self.hand_target(target), 1.0)

        if self.phase == self.TOUCH:
            if state["socket_contact"]:
                self.contact_tip = tip.copy()
                return self.goto(self.FEEL)
            if tip[2] < SOCKET_TOP - 0.004:  # slipped into the slot without touching
                return self.goto(self.INSERT)
            target = np.array([*self.nominal[:2], SOCKET_TOP - 0.01])
            speed = TOUCH_SPEED if tip[2] < SOCKET_TOP + 0.004 else 0.3
            return self.servo(*self.hand_target(target), 1.0, max_speed=speed)

        if self.phase == self.FEEL:
            if self.phase_steps >= FEEL_STEPS:
                return self.goto(self.CORRECT)
            return self.servo(*self.hand_target(self.contact_tip - [0.0, 0.0, PRESS]), 1.0, max_speed=0.3)

        if self.phase == self.CORRECT:
            in_slot = tip[2] < SOCKET_TOP - 0.002
            if np.linalg.norm(tip[:2] - self.slot[:2]) < ALIGN_TOL and (in_slot or tip[2] > SOCKET_TOP):
                return self.goto(self.INSERT)
            target = np.array([*self.slot[:2], tip[2] if in_slot else SOCKET_TOP + LIFT])
            return self.servo(*self.hand_target(target), 1.0, max_speed=0.5)

        if self.phase == self.INSERT:
            # Push down; with no progress for a while, pull back out and align again.
            if state["depth"] > self.best_depth + 0.0005:
                self.best_depth, self.stuck = state["depth"], 0
            else:
                self.stuck += 1
            if self.stuck >= STUCK_STEPS:
                return self.goto(self.RETRACT)
            target = np.array([*self.slot[:2], SOCKET_TOP - INSERT_DEPTH])
            return self.servo(*self.hand_target(target), 1.0, max_speed=0.4)

        # RETRACT
        if tip[2] > SOCKET_TOP + 0.001:
            return self.goto(self.CORRECT)
        target = np.array([*self.slot[:2], SOCKET_TOP + RETRACT_HEIGHT])
        return self.servo(*self.hand_target(target), 1.0, max_speed=0.5)
