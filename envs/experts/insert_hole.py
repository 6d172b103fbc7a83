"""Scripted expert of Insert Hole: feel the bore's wall turn the peg, estimate the tilt, insert, follow.

What it reads (suite v1 rules, ``envs.experts.base``):
- at reset, from ``privileged_state()``, what the camera sees: the entry centre E (from the housing's
  pose) and the peg's tip in the hand frame (the peg is in the air, in view), nothing later;
- every step: the hand's measured pose (``env.hand_pos``/``hand_quat``, what ``proprio`` holds),
  the controller's target (``servo``), the tilt prior's range (``env.ranges["tilt"]``), the pads'
  pixel pitch, and, with ``touch=True`` only, the indentation maps ``tactile_depth_*`` and the
  shear fields ``tactile_shear_*`` of the observation it is given;
- never the tilt, the bore's axis, or the peg's pose once it can meet the hidden bore.

Perception (``felt``): the peg imprints a band along each pad (image rows). A line fitted through
the band's centre on each row (``band_pose``, in mm) gives the band's angle in the pad's plane,
which is the peg's angle in the hand about the pads' normal (both pads see the same angle: their
image columns both run along the pad's x), and its offset across the pad. ``turn`` and ``shift``
are their changes since the first observation of the episode. ``slip``, the peg's slide along
its axis in the grasp, is minus the mean shear along the image rows under the band (the gel moves
with the peg; the shear field saturates at ``envs.tactile.MAX_SHEAR_MM``); it corrects the tip's
estimated position. Nothing felt (fewer than ``envs.experts.imprint.MIN_BAND_ROWS`` touched rows on a pad, e.g.
``envs.blank_touch(obs)``) reads as no turn, shift or slip: the prior.

Phases:

0. APPROACH: hand pointing straight down, the peg's tip brought 16 mm above E, over E.
1. PROBE: the hand straight down (1.5 mm per step; 0.4 mm once a turn above 0.5° is felt). While
   the peg turns, the expert records the peg's angle in the world (hand angle + turn) against the
   hand's descent: pressed against the bore's wall, the tip follows the bore's axis, so the peg
   turns at ``tan(tilt) / L`` per unit of descent (L the tip's distance from the grasp). The probe
   stops once the turn exceeds ``FELT_TURN`` (3°) with at least ``MIN_SAMPLES`` recorded steps,
   or the turn exceeds ``STOP_TURN`` (4.5°, below the task's 6° jam), or the tip is 30 mm below E;
   the estimate is ``atan(L * rate)``, clipped to the prior's range, or 0 (the prior's mean) if
   too little was felt.
2. RETREAT: straight back up to the approach point (the peg leaves the bore; its turn in the grasp
   stays, and is measured there: ``held_turn``).
3. ALIGN: in the air, the hand turned to ``estimate - held_turn`` so that the peg lies on the
   estimated axis, its tip 16 mm above E on that axis.
4. INSERT: the tip down the estimated axis at 2 mm per step to 40 mm below E. Once the tip is
   12 mm deep, a change of the felt turn away from ``held_turn`` (beyond 0.5°) means that the wall
   is turning the peg towards the true axis: the estimate (and the hand with it) follows by half
   that change per step, so the wall turns the peg back rather than jamming it.

``touch=False`` (the touch-blind variant) is the same expert with the felt turn always 0 and never a
``tactile_*`` key read: nothing is felt, so it probes, and then inserts, straight down along the
prior's mean tilt (0), the best single guess for a symmetric prior.
"""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.experts.imprint import BAND_DEPTH_MM, band_pose
from envs.rotations import quat_to_mat, rotvec_to_quat

#: Felt turn (rad) from which the probe records the turn against the hand's descent: the bore's
#: wall has met the peg (measured: 14-18 mm below E at 10-30 degrees of tilt, deeper for smaller).
CONTACT_TURN = np.radians(0.5)
#: Felt turn (rad) at which the probe stops and estimates the tilt from the recorded turn rate.
FELT_TURN = np.radians(3.0)
#: Fewest recorded steps for the turn-rate estimate, and the turn (rad) at which the probe stops
#: regardless (the grasp jams at ``MAX_TURN_DEG``).
MIN_SAMPLES = 4
STOP_TURN = np.radians(4.5)
#: Smallest spread (rad) of the recorded peg angles for an estimate.
MIN_TURN_SPREAD = np.radians(0.4)


def _angle_about_y(quat: np.ndarray) -> float:
    """Hand angle (rad) about world y: positive when its -z axis (the peg) points towards -x."""
    down = -quat_to_mat(quat)[:, 2]
    return float(np.arctan2(-down[0], -down[2]))


def _rot_y(angle: float) -> np.ndarray:
    return quat_to_mat(rotvec_to_quat(np.array([0.0, angle, 0.0])))


class InsertHoleExpert(ScriptedExpert):
    """Phases: approach, probe straight down, retreat, align in the air, insert and follow (module docstring)."""

    APPROACH, PROBE, RETREAT, ALIGN, INSERT = range(5)
    approach_height = 0.016  # m, tip above E before the probe (8 mm above the housing's top face)
    probe_depth = 0.030  # m, the probe ends here (tip below E) if it felt too little
    insert_depth = 0.040  # m, deepest goal of the tip along the estimated axis below E
    speed = 0.0015  # m per step of the tip's goal while probing
    slow_speed = 0.0004  # m per step once the wall has met the peg
    insert_speed = 0.002  # m per step of the tip's goal while inserting
    follow_depth = 0.012  # m, tip depth below E along the estimate from which the hand follows the turn
    follow_deadband = np.radians(0.5)  # rad of turn change that the hand does not follow
    follow_gain = 0.5  # fraction of the turn change added to the estimate per step

    def _plan(self) -> None:
        state = self.env.privileged_state()  # at reset: what the camera sees
        self.entry = np.asarray(state["entry_pos"], dtype=np.float64)
        self.tip0 = np.asarray(state["peg_tip_in_hand"], dtype=np.float64)
        self.estimate = 0.0  # rad, the bore's tilt: the prior's best guess until something is felt
        self.depth = -self.approach_height
        self._ref = None  # band pose in the first observation
        self._samples = []  # (hand descent m, peg angle rad) once the wall has met the peg
        self.held_turn = self.held_shift = 0.0  # the peg's pose in the grasp after the probe

    # ----------------------------------------------------------------- perception
    def felt(self, obs) -> tuple[float, float, float]:
        """The peg's turn (rad), shift across the pads (m) and slip along its axis towards the tip
        (m) in the grasp since the first observation, from the imprints (turn, shift) and the shear
        fields (slip: the gel under the band moves with the peg); zeros if nothing is felt, and
        always zeros (without reading touch) for the touch-blind variant."""
        if not self.touch:
            return 0.0, 0.0, 0.0
        poses, slips = [], []
        for side in ("left", "right"):
            depth = obs[f"tactile_depth_{side}"]
            poses.append(band_pose(depth, self.env.pads[side].mm_per_pixel))
            shear = obs.get(f"tactile_shear_{side}")
            if shear is not None and (depth > BAND_DEPTH_MM).any():
                # [..., 1] is along the image rows, towards the palm: a peg sliding towards its
                # tip drags the gel the other way.
                slips.append(-1e-3 * float(shear[..., 1][depth > BAND_DEPTH_MM].mean()))
        if None in poses:
            return 0.0, 0.0, 0.0
        pose = np.mean(poses, axis=0)
        if self._ref is None:
            self._ref = pose
        slip = float(np.mean(slips)) if len(slips) == 2 else 0.0
        return float(pose[0] - self._ref[0]), float(pose[1] - self._ref[1]), slip

    def tip_in_hand(self, turn: float, shift: float, slip: float = 0.0) -> np.ndarray:
        """The tip in the hand frame, the peg turned ``turn`` about the tool centre point, shifted
        ``shift`` along the hand's x and slid ``slip`` along its axis towards the tip."""
        axis = _rot_y(turn) @ (self.tip0 / np.linalg.norm(self.tip0))
        return _rot_y(turn) @ self.tip0 + slip * axis + [shift, 0.0, 0.0]

    def _estimate_tilt(self) -> float:
        """The bore's tilt from the rate at which the peg turned as the hand went down once the
        wall met it: the tip follows the bore's axis, so it moves sideways ``tan(tilt)`` per unit
        of descent and the peg turns by that over L, the tip's distance from the grasp. 0 (the
        prior) if too little was felt; kept inside the prior's range."""
        if len(self._samples) < MIN_SAMPLES:
            return 0.0
        descent, angle = np.asarray(self._samples).T
        if np.ptp(angle) < MIN_TURN_SPREAD:
            return 0.0
        dc = descent - descent.mean()
        rate = float(dc @ (angle - angle.mean()) / (dc @ dc))  # rad per m of descent
        low, high = self.env.ranges["tilt"]  # the prior
        return float(np.clip(np.arctan(np.linalg.norm(self.tip0) * rate), low, high))

    # ----------------------------------------------------------------- control
    def act(self, obs) -> np.ndarray:
        turn, shift, slip = self.felt(obs)
        tip_h = self.tip_in_hand(turn, shift, slip)
        vertical = np.array([1.0, 0.0, 0.0, 0.0])
        if self.phase == self.APPROACH:
            pos = self.entry + [0.0, 0.0, self.approach_height] - tip_h
            if self.at(pos, vertical, tol=0.002, rot_tol=0.02) or self.phase_steps > 40:
                self.next_phase()
            return self.servo(pos, vertical, 1.0)

        tip = self.env.hand_pos + quat_to_mat(self.env.hand_quat) @ tip_h
        if self.phase == self.PROBE:  # straight down, the hand vertical, until the wall turns the peg
            below = self.entry[2] - tip[2]
            if abs(turn) > CONTACT_TURN:
                # The peg's angle in the world (hand + turn): unlike the turn alone, not moved by
                # the hand's jitter when the wall holds the tip.
                self._samples.append((-self.env.hand_pos[2], _angle_about_y(self.env.hand_quat) + turn))
            enough = abs(turn) > FELT_TURN and len(self._samples) >= MIN_SAMPLES
            if enough or abs(turn) > STOP_TURN or below > self.probe_depth:
                self.estimate = self._estimate_tilt()
                self.next_phase()  # RETREAT
            else:  # the hand (not the estimated tip) straight down: the wall alone moves the tip
                self.depth += self.speed if not self._samples else self.slow_speed
                return self.servo(self.entry + [0.0, 0.0, -self.depth] - self.tip0, vertical, 1.0)

        if self.phase == self.RETREAT:  # back up out of the mouth, the hand still vertical
            pos = self.entry + [0.0, 0.0, self.approach_height] - tip_h
            if self.at(pos, tol=0.002):
                self.next_phase()
            return self.servo(pos, vertical, 1.0, max_speed=0.5)

        axis = np.array([-np.sin(self.estimate), 0.0, -np.cos(self.estimate)])
        # The hand angle that puts the peg onto the estimated axis, with the peg's turn in the grasp
        # as felt in the air after the retreat (frozen: inside the bore, the wall changes the turn).
        if self.phase == self.ALIGN and self.phase_steps == 0:
            self.held_turn, self.held_shift = turn, shift
        tip_h = self.tip_in_hand(self.held_turn, self.held_shift, slip)
        hand_angle = self.estimate - self.held_turn
        quat = rotvec_to_quat(np.array([0.0, hand_angle, 0.0]))
        if self.phase == self.ALIGN:  # in the air: turn the peg onto the estimated axis above E
            pos = self.entry - self.approach_height * axis - _rot_y(hand_angle) @ tip_h
            if self.at(pos, quat, tol=0.002, rot_tol=0.02) or self.phase_steps > 30:
                self.depth = -self.approach_height
                self.next_phase()
            return self.servo(pos, quat, 1.0, max_speed=0.6)

        # INSERT: down the estimated axis. Inside the bore, a wall that turns the peg in the grasp
        # away from its turn after the retreat says that the estimate is off, towards that turn:
        # the estimate (and with it the hand) follows, so the wall turns the peg back.
        error = turn - self.held_turn
        if self.depth > self.follow_depth and abs(error) > self.follow_deadband:
            low, high = self.env.ranges["tilt"]
            self.estimate = float(np.clip(self.estimate + self.follow_gain * error, low, high))
        self.depth = min(self.insert_depth, self.depth + self.insert_speed)
        pos = self.entry + self.depth * axis - _rot_y(hand_angle) @ tip_h
        return self.servo(pos, quat, 1.0)
