"""Scripted expert of Insert Tube: through the slot, sweep the tube until the socket's rim stops its tip, insert.

What it reads (suite v1 rules, ``envs.experts.base``):
- at reset, from ``privileged_state()``, what the camera sees: the slot's centre (from the stand's
  pose) and the tube's tip in the hand frame (the tube is in the air, in view), nothing later;
- every step: the hand's measured pose (``env.hand_pos``/``hand_quat``, what ``proprio`` holds), the
  controller's target (``servo``), the offset prior's range (``env.ranges["socket_dx"]``), the pads'
  pixel pitch, and, with ``touch=True`` only, the indentation maps ``tactile_depth_*``;
- never the socket's offset, its contacts, or the tube's pose once it is in the stand.

Perception (``felt_turn``): the tube imprints a band along each pad; its angle (``band_pose``, both
pads averaged) less its angle in the first observation is the tube's turn in the grasp about the
pads' normal. Swept along +x with its tip below the socket's collar, the tube is free until its tip
meets the collar's outer wall, the rim: the tip stops there while the hand moves on, so the tube
turns in the grasp (about 0.9 degrees per mm of the hand's travel, the tip 70 mm below the grasp).
Nothing felt (no band on a pad, e.g. ``envs.blank_touch(obs)``) means the expert cannot feel the
rim: it acts as the touch-blind variant.

Phases:

0. APPROACH: hand pointing straight down, the tip ``APPROACH_HEIGHT`` above the slot: over its -x
   end, ``RUN_UP`` behind the prior's lowest rim (full), or over the prior's mean socket (blind).
1. DESCEND (full only): the tip straight down through the slot to ``SWEEP_HEIGHT`` above the board,
   below the collar's top.
2. SWEEP (full only): along +x at ``SWEEP_SPEED`` a step until the felt turn exceeds ``RIM_TURN``:
   the tip (from the measured hand pose and the felt turn) is then against the rim, so the bore's
   axis is ``COLLAR_HALF + TUBE_RADIUS`` further along. A sweep past the prior's farthest rim without
   a felt turn leaves the prior's mean.
3. LIFT: the tip straight up to ``CLEAR`` above the collar's top, backed ``BACK_OFF`` off the rim.
4. ALIGN: the hand turned back by the tube's turn in the grasp (so that the tube is vertical), the
   tip over the estimated axis, ``CLEAR`` above the collar's top.
5. INSERT: the tip straight down to ``INSERT_DEPTH`` below the collar's top.

``touch=False`` (the touch-blind variant) never reads a ``tactile_*`` key: it cannot feel the rim,
and a sweep would only drive the tube into it, so it goes straight over the prior's mean socket
offset (0, the best single guess for a symmetric prior) and inserts there.
"""

from __future__ import annotations

import numpy as np

from envs.experts.base import ScriptedExpert
from envs.experts.imprint import band_pose
from envs.rotations import quat_to_mat, rotvec_to_quat
from envs.tasks.insert_tube import COLLAR_HALF, COLLAR_TOP, BOARD_TOP, PLATE_TOP, TUBE_RADIUS

#: Tip height (m) above the top plate before going through the slot.
APPROACH_HEIGHT = 0.012
#: How far (m) behind the prior's nearest rim contact (tip axis at the collar's outer wall less the
#: tube's radius) the sweep starts.
RUN_UP = 0.004
#: Tip height (m) above the board while sweeping (6 mm below the collar's top: the tube's rounded
#: tip, radius 6 mm, meets the collar's wall with its side).
SWEEP_HEIGHT = 0.004
#: Tip travel (m) per step while sweeping.
SWEEP_SPEED = 0.0015
#: Felt turn (rad) at which the tip counts as against the rim (the action noise's jitter turns the
#: free tube by at most about 0.25 degrees).
RIM_TURN = np.radians(0.5)
#: Tip height (m) above the collar's top for the move over the bore.
CLEAR = 0.006
#: How far (m) the tip backs off the rim, along -x, as it lifts.
BACK_OFF = 0.002
#: Tip depth (m) below the collar's top at the end of the insertion.
INSERT_DEPTH = 0.019
#: Insertion speed (m per step of the tip's goal).
INSERT_SPEED = 0.003


class InsertTubeExpert(ScriptedExpert):
    """Phases: approach, descend through the slot, sweep to the rim, lift, align, insert (module docstring)."""

    APPROACH, DESCEND, SWEEP, LIFT, ALIGN, INSERT = range(6)

    def _plan(self) -> None:
        state = self.env.privileged_state()  # at reset: what the camera sees
        self.slot = np.asarray(state["slot_centre"], dtype=np.float64)
        self.tip0 = np.asarray(state["tube_tip_in_hand"], dtype=np.float64)
        low, high = self.env.ranges["socket_dx"]
        self.estimate = 0.5 * (low + high)  # the socket's offset along the slot: the prior's mean until the rim is felt
        self._start = low - COLLAR_HALF - TUBE_RADIUS - RUN_UP  # tip x (slot frame) where the sweep starts
        self._end = high - COLLAR_HALF - TUBE_RADIUS  # the farthest rim contact
        self._ref = None  # band angle in the first observation
        self.sweeping = None  # decided at the first observation: whether the band is felt
        self.held_turn = 0.0

    # ----------------------------------------------------------------- perception
    def felt_turn(self, obs) -> float | None:
        """The tube's turn (rad) in the grasp since the first observation, from the bands on both
        pads; None if a pad shows no band (nothing felt), always None for the touch-blind variant."""
        if not self.touch:
            return None
        pads = self.env.pads
        poses = [band_pose(obs[f"tactile_depth_{side}"], pads[side].mm_per_pixel) for side in ("left", "right")]
        if None in poses:
            return None
        angle = 0.5 * (poses[0][0] + poses[1][0])
        if self._ref is None:
            self._ref = angle
        return angle - self._ref

    def _tip_in_hand(self, turn: float) -> np.ndarray:
        """The tip in the hand frame, the tube turned ``turn`` about the tool centre point."""
        return quat_to_mat(rotvec_to_quat(np.array([0.0, turn, 0.0]))) @ self.tip0

    # ----------------------------------------------------------------- control
    def act(self, obs) -> np.ndarray:
        turn = self.felt_turn(obs)
        if self.sweeping is None:
            self.sweeping = turn is not None
        turn = 0.0 if turn is None else turn
        vertical = np.array([1.0, 0.0, 0.0, 0.0])
        tip_h = self._tip_in_hand(turn)
        sweep_z = BOARD_TOP + SWEEP_HEIGHT - PLATE_TOP  # tip heights in the slot's frame
        clear_z = COLLAR_TOP + CLEAR - PLATE_TOP
        if self.phase == self.APPROACH:
            x = self._start if self.sweeping else self.estimate
            pos = self.slot + [x, 0.0, APPROACH_HEIGHT] - tip_h
            if self.at(pos, vertical, tol=0.002, rot_tol=0.02) or self.phase_steps > 40:
                self.next_phase()
                if not self.sweeping:
                    self.phase = self.ALIGN
            else:
                return self.servo(pos, vertical, 1.0)

        if self.phase == self.DESCEND:
            pos = self.slot + [self._start, 0.0, sweep_z] - tip_h
            if self.at(pos, tol=0.002) or self.phase_steps > 20:
                self.next_phase()
                self._x = self._start
            else:
                return self.servo(pos, vertical, 1.0)

        if self.phase == self.SWEEP:
            tip = self.env.hand_pos + quat_to_mat(self.env.hand_quat) @ tip_h - self.slot
            if abs(turn) > RIM_TURN:
                self.estimate = float(tip[0] + COLLAR_HALF + TUBE_RADIUS)
                self.next_phase()
            elif self._x > self._end + SWEEP_SPEED:
                self.next_phase()  # nothing met: the prior's mean
            else:
                self._x += SWEEP_SPEED
                return self.servo(self.slot + [self._x, 0.0, sweep_z] - self.tip0, vertical, 1.0)

        if self.phase == self.LIFT:
            if self.phase_steps == 0:
                self._lift_x = self._x - BACK_OFF
            pos = self.slot + [self._lift_x, 0.0, clear_z] - tip_h
            if self.at(pos, tol=0.002) or self.phase_steps > 15:
                self.next_phase()
            else:
                return self.servo(pos, vertical, 1.0)

        # ALIGN and INSERT: the hand turned back by the tube's turn in the grasp (as felt when the
        # alignment starts, in the air), the tube vertical over the estimated axis.
        if self.phase == self.ALIGN and self.phase_steps == 0:
            self.held_turn = turn
            self._depth = -CLEAR
        quat = rotvec_to_quat(np.array([0.0, -self.held_turn, 0.0]))
        tip_v = self.tip0  # the tip in the world, relative to the hand, with the tube vertical
        if self.phase == self.ALIGN:
            pos = self.slot + [self.estimate, 0.0, clear_z] - tip_v
            if self.at(pos, quat, tol=0.0015, rot_tol=0.02) or self.phase_steps > 30:
                self.next_phase()
            return self.servo(pos, quat, 1.0, max_speed=0.6)

        # INSERT: straight down the estimated axis.
        self._depth = min(INSERT_DEPTH, self._depth + INSERT_SPEED)
        pos = self.slot + [self.estimate, 0.0, COLLAR_TOP - PLATE_TOP - self._depth] - tip_v
        return self.servo(pos, quat, 1.0)
