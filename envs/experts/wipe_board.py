"""Scripted expert of WipeBoard: slide the open pads around the board's edge, lower the upper pad until it
feels the surface, and wipe the trace holding the force it reads from the indentation."""

from __future__ import annotations

import math

import numpy as np

from envs.base import MAX_GAP
from envs.experts.base import ScriptedExpert
from envs.tasks.wipe_board import BOARD_TOP, HAND_QUAT, SEGMENT_PITCH

#: The gripper fully open: the upper finger bears on its joint limit, the pads ``MAX_GAP`` apart.
GRIP = -1.0
#: How far (m) behind the free edge, along -x, the pads line up before sliding over the board.
LINE_UP = 0.03
#: Clearance (m) above the highest surface of the prior at the pad's y before the slow descent.
APPROACH = 0.001
#: Descent of the commanded face (m per step) while feeling for the surface: fast, since the jolt of
#: the first touch (up to this much past the surface, about 14 N) lasts a step, which the task's 1 s
#: force limit hardly feels; and a search that feels nothing (a blank sensor) is over in a few steps.
DESCENT = 0.004
#: Force (N) above which the pad counts as on the surface.
CONTACT_FORCE = 0.5
#: The press while wiping: the commanded face ``D0 + F / K`` m below the surface holds a normal
#: force F (the arm and the gel together, fitted to the sliding pad under the collection's action
#: noise: 2.8 N per mm, 1.7 N with the commanded face at the surface, as the lagging hand still
#: presses; residual 0.7 N).
D0 = -0.0006
K = 2800.0
#: The force (N) the wipe holds: inside the task's window (2-11 N), nearer its lower end, which
#: a jolt of the action noise (1 mm a step: about 2.8 N) crosses for a step without harm.
TARGET_FORCE = 5.0
#: Weight of each new reading in the running estimate of the surface's height.
SMOOTHING = 0.6
#: Wiping speed along the trace (m per step) and how far (m) past the trace's end segments the pad's
#: centre starts and ends a stroke (beyond the pad's half width, 7.15 mm, so that it sweeps them all).
WIPE_SPEED = 0.003
OVERSHOOT = 0.008
#: At most this many strokes, alternating in direction, while segments are left.
MAX_STROKES = 4
#: Lift (m) of the commanded face above the surface's estimate once done.
LIFT = 0.006


class WipeBoardExpert(ScriptedExpert):
    """Phases: line up behind the free edge (the upper pad above the board's height, the lower one
    below it), slide over the board to the trace's start, descend ``DESCENT`` a step feeling for the
    surface, wipe along the trace at ``WIPE_SPEED`` holding ``TARGET_FORCE`` (stroke after stroke,
    reversing, while the camera shows segments left), lift off.

    Perception (touch only from the observation, the indentation maps ``tactile_depth_*``): by the
    gel's material model (``envs.tactile``) the press force is ``k A_px sum(depth)``. Each step in
    contact it estimates the surface's height under the pad as the commanded face's height plus
    ``D0 + F / K`` (the press that holds F), smooths it, and commands the face ``D0 + TARGET_FORCE /
    K`` below it; a step without contact caps the estimate at the commanded face plus ``D0``. Felt
    nothing down to the lowest surface of the prior (``envs.blank_touch``: every real surface would
    have been felt by then), it falls back on its prior and wipes as the touch-blind expert
    (``touch=False``, which never reads a ``tactile_*`` key) does from the start: at the depth that
    holds its target on the prior's nominal board, the rendered one, flat.

    Privileged state it reads (what the camera sees): the board's free edge, the trace's segments
    and which are erased. Never the surface's drop or tilt, nor the force. It servos the commanded
    pose (``env.target_pos``).
    """

    LINE, SLIDE, DESCEND, WIPE, LIFT_OFF = range(5)

    def _plan(self) -> None:
        state = self.env.privileged_state()
        segments = state["segments"]
        self._x = float(segments[0, 0])
        reach = 0.5 * SEGMENT_PITCH + OVERSHOOT
        self._ends = (float(segments[0, 1]) - reach, float(segments[-1, 1]) + reach)
        self._board_y = float(state["board_pos"][1])
        self._edge_x = float(state["free_edge_x"][0])
        lo, hi = self.env.ranges["surface_drop_mm"]
        self._drops = (1e-3 * lo, 1e-3 * hi)
        self._slope = math.tan(math.radians(max(map(abs, self.env.ranges["tilt_deg"]))))
        pad = self.env.pads["left"]
        self._newtons_per_mm3 = pad.stiffness * pad.pixel_area  # N per mm of summed depth
        self._surface = None  # the running estimate of the surface's height under the pad (m)
        self._felt_nothing = False  # no contact down to the lowest surface of the prior: touch is blank
        self._face = None  # the commanded face's height while descending (m)
        self._stroke = 0

    def press_force(self, obs) -> float:
        """The upper pad's normal force (N) as its indentation map shows it."""
        if not self.touch or "tactile_depth_left" not in obs:
            return 0.0
        return self._newtons_per_mm3 * float(obs["tactile_depth_left"].sum())

    def _bounds(self, y: float) -> tuple[float, float]:
        """The lowest and highest height (m) the real surface can have at ``y`` under the prior."""
        tilt = self._slope * abs(y - self._board_y)
        return BOARD_TOP - self._drops[1] - tilt, BOARD_TOP - self._drops[0] + tilt

    def _tcp(self, x: float, y: float, face: float) -> np.ndarray:
        return np.array([x, y, face - MAX_GAP / 2.0])

    def _commanded_face(self) -> float:
        return float(self.env.target_pos[2]) + MAX_GAP / 2.0

    def _feel(self, obs, y: float) -> None:
        """Update the surface's estimate from this observation (the full expert only)."""
        if not self.touch or self._felt_nothing:
            return
        force = self.press_force(obs)
        low, high = self._bounds(y)
        face = self._commanded_face()
        if force >= CONTACT_FORCE:
            reading = face + D0 + force / K
            self._surface = reading if self._surface is None else SMOOTHING * reading + (1 - SMOOTHING) * self._surface
        elif self._surface is not None:
            self._surface = min(self._surface, face + D0)
        if self._surface is not None:
            self._surface = min(max(self._surface, low), high)

    def act(self, obs) -> np.ndarray:
        y0 = self._ends[0]
        if self.phase == self.LINE:
            behind = self._tcp(self._edge_x - LINE_UP, y0, self._bounds(y0)[1] + APPROACH)
            if self.at(behind, HAND_QUAT, tol=0.004, rot_tol=0.05):
                self.next_phase()
            return self.servo(behind, HAND_QUAT, GRIP)
        if self.phase == self.SLIDE:
            over = self._tcp(self._x, y0, self._bounds(y0)[1] + APPROACH)
            if self.at(over, HAND_QUAT, tol=0.002, rot_tol=0.05) or self.phase_steps >= 15:
                self._face = self._bounds(y0)[1] + APPROACH
                self.next_phase()
            return self.servo(over, HAND_QUAT, GRIP, max_speed=0.7)
        if self.phase == self.DESCEND:
            self._feel(obs, y0)
            press = D0 + TARGET_FORCE / K
            # The search ends at the lowest surface of the prior (full) or at the nominal one (blind).
            floor = (self._bounds(y0)[0] if self.touch else BOARD_TOP) - press
            if self._surface is not None or self._face <= floor:
                if self._surface is None:
                    # Felt nothing where every surface of the prior would have been felt: wipe on the prior.
                    self._felt_nothing = self.touch
                    self._surface = BOARD_TOP
                self.next_phase()
                return self.act(obs)
            self._face = max(self._face - DESCENT, floor)
            return self.servo(self._tcp(self._x, y0, self._face), HAND_QUAT, GRIP)
        if self.phase == self.WIPE:
            y = float(self.env.target_pos[1])
            self._feel(obs, y)
            end = self._ends[(self._stroke + 1) % 2]
            erased = self.env.privileged_state()["erased"]
            if abs(end - y) < 0.5 * WIPE_SPEED:
                self._stroke += 1
                if erased.all() or self._stroke >= MAX_STROKES:
                    self._lift_y = y
                    self.next_phase()
                    return self.act(obs)
                end = self._ends[(self._stroke + 1) % 2]
            step = float(np.clip(end - y, -WIPE_SPEED, WIPE_SPEED))
            face = self._surface - D0 - TARGET_FORCE / K
            return self.servo(self._tcp(self._x, y + step, face), HAND_QUAT, GRIP)
        # LIFT_OFF: straight up off the surface, and hold there.
        return self.servo(self._tcp(self._x, self._lift_y, self._surface + LIFT), HAND_QUAT, GRIP)
