"""Scripted expert of PressToaster: slide the pads around the knob, press until the latch clicks, let go."""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.tasks.press_toaster import HAND_QUAT, KNOB_RADIUS, OVERTRAVEL

#: The gripper fully open: the pads 9 cm apart around the 8 mm knob, the upper one presses, the
#: lower one stays clear. Open, the upper finger presses against its joint limit, not against its
#: position servo (1.5 N/mm, which would open the gap in ``proprio`` by the press force).
GRIP = -1.0
PAD_GAP = 0.09
#: Clearance (m) of the upper pad above the knob's top before the press.
HOVER = 0.001
#: How far (m) behind the knob, along -x, the pads line up before sliding over it.
LINE_UP = 0.035
#: Descent of the commanded hand (m per step) while pressing.
PRESS_RATE = 0.001
#: Press force (N) above which the pad counts as on the knob.
CONTACT_FORCE = 0.2
#: The latch is felt when the press force (the larger of the last two steps' forces: the action
#: noise's jitter lifts the pad off the knob for a step now and then) falls below this fraction of
#: its peak since contact, once that peak has reached ``CLICK_PEAK`` (the ramp's resistance lifts
#: it above 4 N for every latch depth, the spring alone to 3.4 N only past the deepest latch; below
#: it, the drops are the knob bouncing off the pad).
DROP_FRACTION = 0.6
CLICK_PEAK = 2.5
#: How much further (m) the press goes once the click is felt, before lifting off: the drop can
#: come a step before the ball is over the catch (the action noise lifting the pad on the ramp).
PAST_CLICK = 0.001
#: Lift (m) of the hand above the press's start once released: the upper pad clears the knob, the
#: lower one stays below it.
LIFT = 0.005
#: The touch-blind press: the commanded hand's descent (m) below the pad's first-contact height at
#: which it lets go, the prior's middle latch plus half the window in which the lever latches
#: without reaching its stop (the catch holds the lever about 2 mm below the click; the stop is
#: ``OVERTRAVEL`` past it).
BLIND_EXTRA = 0.5 * (0.002 + OVERTRAVEL)


class PressToasterExpert(ScriptedExpert):
    """Phases: line up behind the knob (pads ``PAD_GAP`` apart around its height), slide over it,
    press down ``PRESS_RATE`` a step feeling for the latch, lift the upper pad off (the lower
    one stays below the knob).

    Perception (touch only from the observation, the indentation maps ``tactile_depth_*``): by the
    gel's material model (``envs.tactile``) the press force is ``k A_px sum(depth)`` over both pads
    (only the upper one touches). The press stops at the latch's click: the force falling below
    ``DROP_FRACTION`` of its peak since contact, once that peak exceeds ``CLICK_PEAK`` (the ramp's
    resistance vanishes as the ball snaps in, and the lever runs ahead of the pad); it presses
    ``PAST_CLICK`` further and lifts off. Felt nothing at all by the touch-blind depth
    (``envs.blank_touch``), it lets go there, as the touch-blind expert (``touch=False``, which never
    reads a ``tactile_*`` key) always does: at the prior's middle latch depth plus ``BLIND_EXTRA``.
    Felt contact but no click by the prior's deepest latch plus the stop's overtravel, it lets go.

    Privileged state it reads (what the camera sees): the knob's rest position. Never the latch, the
    jam or the pads' contacts. Pressing and lifting servo the commanded pose (``env.target_pos``).
    """

    LINE, SLIDE, PRESS, LIFT_OFF = range(4)

    def _plan(self) -> None:
        lo, hi = self.env.ranges["latch_depth_mm"]
        self._blind_depth = 0.5e-3 * (lo + hi) + BLIND_EXTRA
        self._max_depth = 1e-3 * hi + OVERTRAVEL
        pad = self.env.pads["left"]
        self._newtons_per_mm3 = pad.stiffness * pad.pixel_area  # N per mm of summed depth
        self._peak = 0.0
        self._last = 0.0
        self._touched = False
        self._descent = 0.0
        self._click = None  # the descent at which the click was felt

    def press_force(self, obs) -> float:
        """The pads' total normal force (N) as their indentation maps show it."""
        if not self.touch or "tactile_depth_left" not in obs:
            return 0.0
        return self._newtons_per_mm3 * float(obs["tactile_depth_left"].sum() + obs["tactile_depth_right"].sum())

    def act(self, obs) -> np.ndarray:
        knob = self.env.privileged_state()["knob_rest"]
        # The tool centre point with the upper pad HOVER above the knob's top, the knob midway along the pad.
        over = knob + np.array([0.0, 0.0, KNOB_RADIUS + HOVER - 0.5 * PAD_GAP])
        if self.phase == self.LINE:
            behind = over - np.array([LINE_UP, 0.0, 0.0])
            if self.at(behind, HAND_QUAT, tol=0.004, rot_tol=0.05):
                self.next_phase()
            return self.servo(behind, HAND_QUAT, GRIP)
        if self.phase == self.SLIDE:
            if self.at(over, HAND_QUAT, tol=0.002, rot_tol=0.05) or self.phase_steps >= 15:
                self.next_phase()
            return self.servo(over, HAND_QUAT, GRIP, max_speed=0.7)
        if self.phase == self.PRESS:
            now = self.press_force(obs)
            force = max(now, self._last)  # the envelope of two steps: the knob bounces off the pad for a step
            self._last = now
            self._touched |= force > CONTACT_FORCE
            self._peak = max(self._peak, force)
            if self._click is None and self._peak >= CLICK_PEAK and force < DROP_FRACTION * self._peak:
                self._click = self._descent
            # Descent below the pad's first-contact height (HOVER above it now).
            limit = self._max_depth if self._touched else self._blind_depth
            if self._click is not None:
                limit = self._click + PAST_CLICK - HOVER
            if self._descent >= limit + HOVER:
                self.next_phase()
                return self.act(obs)
            self._descent += PRESS_RATE
            return self.servo(over - np.array([0.0, 0.0, self._descent]), HAND_QUAT, GRIP)
        # LIFT_OFF: straight up until the upper pad is clear of the knob, and hold there.
        return self.servo(over + np.array([0.0, 0.0, LIFT]), HAND_QUAT, GRIP)
