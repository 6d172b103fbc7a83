"""Scripted expert of PullOutDrawer: pinch the handle lightly, pull, and squeeze as hard as the shear says the pull needs."""

from __future__ import annotations

import numpy as np

from envs.base import MAX_GAP, MIN_HALF_GAP
from envs.experts.base import ScriptedExpert
from envs.tasks.pull_out_drawer import HANDLE_FRICTION, HANDLE_HALF_THICKNESS, OPEN_TARGET, grasp_quat

#: Finger servo stiffness (N/m): squeeze = FINGER_KP x (half gap - commanded half gap) (``assets/common.xml``).
FINGER_KP = 1500.0
#: The squeeze (N per pad) of the first, light pinch: below the task's SQUEEZE_FLOOR (2 N).
FIRST_SQUEEZE = 1.5
#: Growth of the shear's mean, as a fraction of the hand's advance in the same step, above which the
#: handle counts as slipping (a held handle creeps by far less: about 0.1 mm a step at 11 N).
SLIP_FRACTION = 0.35
HELD_SLIP_FRACTION = 0.6
#: Factor by which the squeeze grows on each step the handle slips (below the task's 1.4 ratio).
SLIP_STEP = 1.2
#: Squeeze margin of the prior's squeeze over the one that holds the prior's middle drawer.
MARGIN = 1.25
#: The prior's middle drawer (N of friction, the log-middle of 3-27 N).
PRIOR_LOAD = 9.0
#: Shear along the pull (mm) near the field's 1.5 mm limit: the expert lets go for a step so that
#: the field re-anchors (a saturated field no longer tells a held handle from a slipping one).
SATURATED_MM = 1.1
#: Pulling speed, in units of the translation step: slow until the handle has held for
#: ``HELD_STEPS`` steps (a slip then costs little of the field's range), then fast.
FEEL_SPEED = 0.2
PULL_SPEED = 0.4
HELD_STEPS = 3


def gripper_action(half_command: float) -> float:
    """The gripper action whose target half gap is ``half_command`` m (``envs.base``'s mapping inverted)."""
    return float(np.clip(1.0 - 2.0 * (half_command - MIN_HALF_GAP) / (MAX_GAP / 2.0 - MIN_HALF_GAP), -1.0, 1.0))


def shear_along_pull(obs) -> float | None:
    """The in-plane gel displacement along the pull (mm; ``tactile_shear_*[..., 0]``): the average of
    the two pads' means over their pixels in contact, or None unless both pads feel contact. (A
    twist of the hand about the vertical moves the two pads' gels in opposite directions on the
    handle's faces, 20 mm from its centre: the average cancels it.)"""
    means = []
    for side in ("left", "right"):
        inside = obs[f"tactile_depth_{side}"] > 0.0
        if not inside.any():
            return None
        means.append(float(obs[f"tactile_shear_{side}"][..., 0][inside].mean()))
    return 0.5 * (means[0] + means[1])


class PullOutDrawerExpert(ScriptedExpert):
    """Phases: above the handle, down around it, close lightly, pull while regulating the squeeze.

    Perception (touch only from the observation: the shear fields and indentation maps). Each step
    of the pull it compares the change of ``shear_along_pull`` with the hand's measured motion along
    the pull (either way: the action noise jitters the hand): more than ``SLIP_FRACTION`` of it (and
    0.05 mm) is a slip, and the squeeze grows by ``SLIP_STEP`` while the hand waits; a pad that
    feels nothing lost the handle, and the squeeze grows too. A field near its limit
    (``SATURATED_MM``) is re-anchored: the expert lets go for one step and closes again on the
    handle's centre. Held, it pulls, slowly (``FEEL_SPEED``) until ``HELD_STEPS`` steps have held, then
    at ``PULL_SPEED``. It never lowers the squeeze, so it ends within ``SLIP_STEP`` of the lightest
    squeeze that held (below the task's 1.4 ratio). Feeling no contact at all after the grasp
    (``envs.blank_touch``), it falls back to its prior, where the touch-blind expert
    (``touch=False``, which never reads a ``tactile_*`` key) goes at once: it squeezes to ``MARGIN``
    x the squeeze that holds ``PRIOR_LOAD``, then pulls.

    The squeeze is commanded through the finger servos: half gap command = measured half gap
    (``proprio``) - squeeze / ``FINGER_KP``. Privileged state it reads (what the camera sees): the
    handle's position (at reset, and to close again on its centre). It never reads the friction,
    the load, the drawer's opening or the over-squeeze.
    """

    APPROACH, DESCEND, CLOSE, PULL = range(4)

    def _plan(self) -> None:
        self._grasp = self.env.privileged_state()["handle_pos"]
        self._quat = grasp_quat()
        self._squeeze = FIRST_SQUEEZE
        self._shear = None  # last step's shear along the pull
        self._felt = False
        self._held = 0  # consecutive pulling steps without a slip
        self._releasing = False
        self._hand_y = None
        self._pull_y = self._grasp[1]

    def _grip(self, squeeze: float) -> float:
        """Gripper action for ``squeeze`` N per pad on the handle (0: just open)."""
        half = self.env.gap / 2.0 if self.phase == self.PULL else HANDLE_HALF_THICKNESS
        return gripper_action(half - squeeze / FINGER_KP + (0.0005 if squeeze <= 0.0 else 0.0))

    def _feel(self, obs) -> str:
        """Update the squeeze from this step's shear: "slip" (the hand waits), "release" (let go for a
        step: the field is near its limit), or "held"."""
        self._felt = self._felt or bool(obs["tactile_depth_left"].any() or obs["tactile_depth_right"].any())
        s = shear_along_pull(obs)
        if s is None:  # a pad lost the handle: squeeze harder, back on its centre
            self._shear = None
            self._squeeze *= SLIP_STEP
            return "lost"
        # Either way along the pull: the action noise jitters the hand back and forth too.
        rate = 0.0 if self._shear is None else abs(s - self._shear)
        advance = 1000.0 * abs(self._hand_y - self.env.hand_pos[1])  # mm the hand moved along the pull
        self._shear = s
        # Once the handle has held, a slip must be larger (the fast pull's jitter is larger too).
        fraction = SLIP_FRACTION if self._held < HELD_STEPS else HELD_SLIP_FRACTION
        if rate > max(fraction * advance, 0.05):
            self._squeeze *= SLIP_STEP
            self._held = HELD_STEPS if self._held >= HELD_STEPS else 0  # (once held, it stays fast)
            return "release" if abs(s) > SATURATED_MM else "slip"
        if abs(s) > SATURATED_MM:
            return "release"
        self._held += 1
        return "held"

    def act(self, obs) -> np.ndarray:
        grasp = self._grasp
        if self.phase == self.APPROACH:  # above the handle, turned to pinch it, open
            above = grasp + np.array([0.0, 0.0, 0.05])
            if self.at(above, self._quat, tol=0.008, rot_tol=0.06):
                self.next_phase()
            return self.servo(above, self._quat, -1.0)
        if self.phase == self.DESCEND:  # down so that the pads straddle the handle
            if self.at(grasp, self._quat, tol=0.003, rot_tol=0.04) or self.phase_steps >= 25:
                self.next_phase()
            return self.servo(grasp, self._quat, -1.0, max_speed=0.7)
        if self.phase == self.CLOSE:  # close lightly until the fingers stop on the handle
            # (The action noise can keep a finger moving on the handle's play: at most 6 steps.)
            if (self.fingers_settled() or self.phase_steps >= 6) and self.env.gap < 2.0 * HANDLE_HALF_THICKNESS + 0.002:
                self.next_phase()
                self._pull_y = self.env.target_pos[1]
                return self.act(obs)
            return self.servo(grasp, self._quat, self._grip(self._squeeze))
        # PULL along -y, regulating the squeeze.
        squeeze = self._squeeze
        if self._hand_y is None:
            self._hand_y = self.env.hand_pos[1]
        if self.touch and not (self.phase_steps >= 3 and not self._felt):
            if self._releasing:  # re-close after a step open: the field anchors afresh
                self._releasing, self._shear, state = False, None, "slip"
            else:
                state = self._feel(obs)
                if state == "release":
                    self._releasing, squeeze = True, 0.0
        else:  # blind, or nothing felt: squeeze to the prior's squeeze, then pull
            prior = self._prior_squeeze()
            state = "held" if self._squeeze >= prior else "wait"
            self._squeeze = squeeze = max(self._squeeze, min(SLIP_STEP * self._squeeze, prior))
            self._held += state == "held"
        if state == "held":
            speed = PULL_SPEED if self._held >= HELD_STEPS else FEEL_SPEED
            self._pull_y -= speed * self.env.config.max_translation
        elif squeeze <= 0.0 or state == "lost":  # back onto the handle's centre, where the camera sees it
            self._pull_y = float(self.env.privileged_state()["handle_pos"][1])
        else:
            self._pull_y = self.env.hand_pos[1]
        self._hand_y = self.env.hand_pos[1]
        goal_y = grasp[1] - OPEN_TARGET - 0.01
        target = np.array([grasp[0], max(self._pull_y, goal_y), grasp[2]])
        return self.servo(target, self._quat, self._grip(squeeze))

    @staticmethod
    def _prior_squeeze() -> float:
        return MARGIN * PRIOR_LOAD / (2.0 * HANDLE_FRICTION)
