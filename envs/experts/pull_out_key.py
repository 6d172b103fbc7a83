"""Scripted expert of PullOutKey: pinch the head, turn slowly until the detent clicks, pull the key out."""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.tasks.pull_out_key import BOW_HEIGHT, DEG, HOUSING_TOP, RIDGE_HALF_WIDTH_DEG, yaw_quat

#: Turning speed (rad per step) on the way to the search range, where the detent cannot be.
FAST_RATE = 0.08
#: Turning speed (rad per step) while feeling for the detent (about 1.4 deg a step).
SEARCH_RATE = 0.025
#: The search starts this far (deg) before the ridge of the lowest detent the prior allows.
SEARCH_MARGIN_DEG = 4.0
#: Control steps at the start of the search over which the free-turning torque is averaged.
BASELINE_STEPS = 3
#: Twist (deg, above the free-turning baseline) that counts as resistance.
RESIST_DEG = 0.3
#: Consecutive steps of resistance that arm the detector (one step of it can be motion noise).
RESIST_STEPS = 2
#: Twist (deg, below the baseline) that confirms the release, within ``CONFIRM_STEPS`` of the fall.
RELEASE_DEG = 0.2
CONFIRM_STEPS = 3
#: The detent lies this far (deg) before the key angle at which the twist falls through its
#: free-turning level: the ball's friction shifts the fall past the crest (calibrated on seeds 0-99).
RELEASE_OFFSET_DEG = 1.1
#: Steps of holding at the detent before pulling (the key settles onto the hand's angle).
SETTLE_STEPS = 2
#: Pulling speed, in units of the translation step.
PULL_SPEED = 0.8
#: Measured gap (m) below which the fingers count as closed on the key's 8 mm head.
CLOSED_GAP = 0.0078
#: Width (mm) of the pads' active area along the image columns (GelSight Mini).
PAD_WIDTH_MM = 14.3
#: Fewest pixels in contact for an imprint's tilt to count.
MIN_CONTACT_PIXELS = 20


def hand_yaw(quat: np.ndarray) -> float:
    """Yaw of the hand's x axis in the world (the hand points down, roughly)."""
    w, x, y, z = quat
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def wrap(angle: float) -> float:
    """``angle`` (rad) wrapped to [-pi, pi)."""
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def imprint_tilt(depth: np.ndarray) -> float | None:
    """Least-squares slope (mm of indentation per mm across the pad, along the image columns) of
    an imprint over the pixels in contact, or None with fewer than ``MIN_CONTACT_PIXELS``. A flat
    face pressed tilted by a small angle a about the pad's long axis has slope tan(a)."""
    inside = depth > 0.0
    if int(inside.sum()) < MIN_CONTACT_PIXELS:
        return None
    cols = depth.shape[1]
    x = np.broadcast_to(((np.arange(cols) + 0.5) / cols - 0.5) * PAD_WIDTH_MM, depth.shape)[inside]  # (n,) mm
    d = depth[inside]  # (n,) mm
    x = x - x.mean()
    return float((x * (d - d.mean())).sum() / (x * x).sum())


class PullOutKeyExpert(ScriptedExpert):
    """Phases: above the head, down around it, close, turn fast to the search range, turn slowly
    feeling for the detent, turn back onto it, pull.

    Perception (touch only from the observation, the indentation maps ``tactile_depth_*``): a torque
    on the key tilts the head between the pads about the key's axis, so each imprint becomes a
    wedge, deeper at opposite side edges on the two pads. ``imprint_tilt`` fits each imprint's
    slope across the pad; half the difference of the two slopes is the head's twist (deg, positive
    when the key resists the turn), taken relative to its free-turning level (the mean of the
    search's first ``BASELINE_STEPS`` steps). The detent is a resistance (``RESIST_STEPS`` steps above
    ``RESIST_DEG``), then a fall through the free level (interpolated between the steps either
    side), confirmed by a release below ``-RELEASE_DEG`` within ``CONFIRM_STEPS`` steps (an
    unconfirmed fall was noise: the search goes on). The detent is the key angle of that fall less
    ``RELEASE_OFFSET_DEG``. Nothing felt by the end of the prior's range (``envs.blank_touch``), it
    falls back to the prior: the middle of the detent range, where the touch-blind expert
    (``touch=False``, which never reads a ``tactile_*`` key) pulls straight away. Thresholds are in
    degrees of twist, so that they depend on the sensor's geometry but not on its depth scale.

    Privileged state it reads (what the camera sees): the housing's position and keyway yaw, the
    head's world yaw (to align the fingers). It never reads the detent, the jam or the pads'
    contacts. The key's angle while turning comes from the hand's measured yaw (proprio) less the
    offset between hand and head at the grasp; closure on the head comes from the measured gap.
    The hand is held at the grasp point (on the key's axis, at the head's height with the key
    inserted) until the pull: following the head up would lift the key into the ward and jam it.
    """

    APPROACH, DESCEND, CLOSE, TO_SEARCH, SEARCH, SETTLE, PULL = range(7)

    def _plan(self) -> None:
        lo, hi = self.env.ranges["detent_deg"]
        self._search_start = (lo - RIDGE_HALF_WIDTH_DEG - SEARCH_MARGIN_DEG) * DEG
        self._search_end = (hi + RIDGE_HALF_WIDTH_DEG) * DEG
        self._prior = 0.5 * (lo + hi) * DEG
        self._grip_offset = 0.0  # hand yaw - key angle at the grasp
        self._yaw_target = 0.0
        self._signal: list[tuple[float, float]] = []  # (key angle, torque signal) while searching
        self._baseline = None
        self._resisting = 0  # consecutive steps of resistance (kept once it reaches RESIST_STEPS)
        self._candidate = None  # key angle of an unconfirmed fall through the baseline
        self._candidate_step = 0
        self._detent = None  # estimated key angle of the detent

    # ----------------------------------------------------------------- perception
    def _torque_signal(self, obs) -> float | None:
        """The head's twist between the pads (deg; positive when the key resists the turn), as the
        opposite tilts of the two imprints show it, or None if a pad feels nothing."""
        if "tactile_depth_left" not in obs:  # an env built with tactile=False (benchmarks)
            return None
        left = imprint_tilt(obs["tactile_depth_left"])
        right = imprint_tilt(obs["tactile_depth_right"])
        if left is None or right is None:
            return None
        return float(np.degrees(np.arctan(0.5 * (right - left))))

    def _key_angle(self, slot_yaw: float) -> float:
        """The key's angle from the keyway, as the hand's measured yaw implies."""
        return wrap(hand_yaw(self.env.hand_quat) - self._grip_offset - slot_yaw)

    def _feel(self, obs, angle: float) -> None:
        """Update the detector with this step's signal at key ``angle``; sets ``_detent`` on a click:
        resistance (``RESIST_STEPS`` steps above ``RESIST_DEG``), a fall through the baseline (the
        candidate, interpolated between the steps either side), and a release below ``-RELEASE_DEG``
        within ``CONFIRM_STEPS`` steps of it (else the candidate was noise and the search goes on)."""
        if not self.touch:
            return
        s = self._torque_signal(obs)
        if s is None:
            return
        if self._baseline is None:
            self._signal.append((angle, s))
            if len(self._signal) >= BASELINE_STEPS:
                self._baseline = float(np.mean([v for _, v in self._signal]))
                self._signal = []
            return
        s -= self._baseline
        if self._candidate is not None:
            if s < -RELEASE_DEG:
                self._detent = self._candidate - RELEASE_OFFSET_DEG * DEG
            elif len(self._signal) - self._candidate_step >= CONFIRM_STEPS:
                self._candidate, self._resisting = None, 0
        elif self._resisting >= RESIST_STEPS and s < 0.0:
            a0, s0 = self._signal[-1]
            self._candidate = a0 + (angle - a0) * s0 / max(s0 - s, 1e-9)
            self._candidate_step = len(self._signal)
            if s < -RELEASE_DEG:
                self._detent = self._candidate - RELEASE_OFFSET_DEG * DEG
        elif s > RESIST_DEG:
            self._resisting += 1
        elif self._resisting < RESIST_STEPS:
            self._resisting = 0  # a resistance too short to arm the detector was noise
        self._signal.append((angle, s))

    # ----------------------------------------------------------------- phases
    def act(self, obs) -> np.ndarray:
        s = self.env.privileged_state()
        slot_yaw = float(s["slot_yaw"][0])
        # The grasp point: on the key's axis (the housing's centre) at the head's height with the key
        # inserted. It is held until the pull: a hand that followed the head up would lift the key.
        grasp = np.array([*s["housing_pos"][:2], HOUSING_TOP + BOW_HEIGHT])
        if self.phase <= self.CLOSE:
            grip_quat = yaw_quat(float(s["key_yaw"][0]))
            if self.phase == self.APPROACH:  # above the head, aligned with it, open
                above = grasp + np.array([0.0, 0.0, 0.05])
                if self.at(above, grip_quat, tol=0.008, rot_tol=0.06):
                    self.next_phase()
                return self.servo(above, grip_quat, -1.0)
            if self.phase == self.DESCEND:  # down so that the pads straddle the head
                if self.at(grasp, grip_quat, tol=0.003, rot_tol=0.04) or self.phase_steps >= 25:
                    self.next_phase()
                return self.servo(grasp, grip_quat, -1.0, max_speed=0.7)
            # close on the head until the fingers stop with a gap that says the pads hold it
            if self.fingers_settled() and self.env.gap < CLOSED_GAP:
                self._yaw_target = hand_yaw(self.env.target_quat)
                self._grip_offset = wrap(hand_yaw(self.env.hand_quat) - float(s["key_yaw"][0]))
                self.next_phase()
                return self.act(obs)
            return self.servo(grasp, grip_quat, 1.0)

        angle = self._key_angle(slot_yaw)
        if self.phase == self.TO_SEARCH:  # fast to the search range (blind: straight to the prior)
            goal = self._search_start if self.touch else self._prior
            step = float(np.clip(goal - angle, -FAST_RATE, FAST_RATE))
            self._yaw_target = slot_yaw + self._grip_offset + angle + step
            if abs(goal - angle) < 1.0 * DEG:
                if self.touch:
                    self.next_phase()
                else:
                    self._settle_at(self._prior)
            return self.servo(grasp, yaw_quat(self._yaw_target), 1.0)
        if self.phase == self.SEARCH:  # turn slowly, feeling for the detent's click
            self._feel(obs, angle)
            if self._detent is not None:
                self._settle_at(self._detent)
            elif angle > self._search_end:
                self._settle_at(self._prior)  # nothing felt: the prior
            else:
                self._yaw_target += SEARCH_RATE
            return self.servo(grasp, yaw_quat(self._yaw_target), 1.0)
        goal_yaw = slot_yaw + self._grip_offset + self._goal
        if self.phase == self.SETTLE:  # turn to the detent (at most FAST_RATE a step) and hold
            now = hand_yaw(self.env.target_quat)
            self._yaw_target = now + float(np.clip(wrap(goal_yaw - now), -FAST_RATE, FAST_RATE))
            if abs(wrap(goal_yaw - hand_yaw(self.env.hand_quat))) < 0.5 * DEG:
                self._settled += 1
            if self._settled >= SETTLE_STEPS:
                self.next_phase()
            return self.servo(grasp, yaw_quat(self._yaw_target), 1.0)
        # PULL straight up at PULL_SPEED, centred on the axis. The target is only one step ahead in z
        # so that the lateral correction is not scaled away.
        target = np.array([grasp[0], grasp[1], self.env.hand_pos[2] + PULL_SPEED * self.env.config.max_translation])
        return self.servo(target, yaw_quat(goal_yaw), 1.0)

    def _settle_at(self, angle: float) -> None:
        """Go to the SETTLE phase with the goal key ``angle``."""
        self._goal = angle
        self._settled = 0
        self.phase = self.SETTLE - 1
        self.next_phase()
