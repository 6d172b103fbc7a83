"""Wipe board: erase a marker trace from a board whose height and tilt only touch reveals, pressing just hard enough."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from envs.base import MAX_GAP, VisuoTactileEnv
from envs.tasks.press_toaster import HAND_QUAT

#: The rendered board's top above the table (m) and its half extents (x, y) (``wipe_board.xml``).
BOARD_TOP = 0.13
BOARD_HALF = (0.07, 0.09)
#: Half thickness (m) of the board (rendered and real alike).
BOARD_HALF_THICKNESS = 0.005
#: The trace: ``N_SEGMENTS`` marker segments ``SEGMENT_PITCH`` m apart along y, each 10 mm across x
#: and 9 mm along y (``wipe_board.xml``), on the rendered top.
N_SEGMENTS = 7
SEGMENT_PITCH = 0.01
#: The marker's colour; an erased segment is fully transparent (the camera sees the white board).
TRACE_RGBA = (0.1, 0.15, 0.6, 1.0)
#: Normal force (N) of the upper pad on the surface at or above which its face erases what it sweeps.
CLEAR_FORCE = 2.0
#: Force limit (N): the pad's normal force, averaged over the last ``FORCE_WINDOW`` control steps
#: (1 s: a sustained press, not a jolt), above which the coating counts as scratched.
MAX_FORCE = 11.0
FORCE_WINDOW = 20
#: Clearance (m) of the open upper pad's face above the highest surface of the prior at the start.
HOVER = 0.002


class WipeBoardEnv(VisuoTactileEnv):
    """Erase a marker trace from a whiteboard with the gel pad: press hard enough to erase, never so hard
    that it scratches; the board's real height and tilt are hidden.

    ## Description
    A whiteboard (14 x 18 cm, 1 cm thick, white) lies on a dark stand at its +x end, its top 0.13 m
    above the table, its -x edge free. On its top a marker trace runs along y: ``N_SEGMENTS`` = 7
    dark-blue segments, each 10 mm across (x) and 9 mm along the trace, 1 mm apart (a 69 mm line).
    The gripper, turned as in PressToaster (fingers pointing along +x, closing vertically, the left
    pad on top facing down), is fully open (the pads 9 cm apart): it slides in from the free edge
    with the board between its fingers and wipes with the upper pad's face (14.3 mm along y, 18.6 mm
    along x), the lower finger passing under the board. Fully open, the upper finger bears on its
    joint limit rather than on its position servo.

    The board the camera sees is not quite the board the pad meets. The rendered board always sits
    at the prior's nominal height; the real surface (a hidden collision box of the same size, group
    3, ``wipe_board.xml``) lies ``surface_drop_mm`` below it and is tilted by ``tilt_deg`` about x, so
    that its height changes along the trace: ``0.13 - drop + tan(tilt) (y - board_y)`` m at y. This
    stands for a camera that cannot resolve the board's height to the millimetre (about 6 mm a pixel
    there): 6 mm and 3 deg (3.6 mm over the trace) are within a pixel or so. The tactile rays see the
    real surface.

    Erasing (MuJoCo's contact force, every control step). The upper pad's normal force on the real
    surface is the contact sensor ``wipe_force`` (the net force between ``pad_left`` and ``surface``,
    projected on the surface's normal, after each step's physics). A segment is erased when its
    centre lies in the region the pad's face swept in a step (its 14.3 x 18.6 mm rectangle moved
    from its pose after the previous step to its pose now) and the force was at least
    ``CLEAR_FORCE`` = 2 N at both ends of that step: then the segment turns transparent, and the
    camera sees the white board where it was. A light press skips (the force drops to 0 for a step
    now and then): a step with a force under 2 N at either end erases nothing. Sliding at 5 N the
    pad drags with about 1.5 N (friction 0.3) and its markers run to the shear field's limit.

    **Force limit (the documented constraint).** The normal force, averaged over the last
    ``FORCE_WINDOW`` = 20 steps (1 s), may never exceed ``MAX_FORCE`` = 11 N: above it the
    coating counts as scratched for the rest of the episode (``scratched``); success is then
    impossible and the dense reward is 0. Held still, the force grows by about 3.4 N per mm of press
    through the arm and the gel (2.9, 6.3 and 9.7 N with the commanded face 1, 2 and 3 mm into the
    surface); sliding under the collection's action noise, by about 2.8 N per mm (1.7 N with the
    commanded face at the surface: the lagging hand still presses). So the window between erasing
    and scratching is about 3 mm of the hand's height, a quarter of the drop's 12 mm range.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    shear fields, 22-d ``proprio``); nothing task-specific.

    ## Starting state (uniform distributions, drawn in this order)
    | variable (``ranges`` key) | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | board centre x (``board_x``) | ±0.03 | m | yes | camera |
    | board centre y (``board_y``) | ±0.03 | m | yes | camera |
    | trace centre, in from the free edge (``trace_in``) | 0.02-0.045 | m | yes | camera |
    | trace centre along y, from the board's centre (``trace_y``) | ±0.03 | m | yes | camera |
    | hand start from the free edge, along -x (``hand_back``) | 0.04-0.07 | m | yes | proprio |
    | hand start beside the trace's start (``hand_dy``) | ±0.03 | m | yes | proprio |
    | hand start above the sliding height (``hand_dz``) | 0-0.03 | m | yes | proprio |
    | **the real surface's drop below the rendered one** (``surface_drop_mm``) | ±6 | mm | **no** | touch |
    | **the real surface's tilt about x** (``tilt_deg``) | ±3 | deg | **no** | touch |

    ``config.extra[key] = (low, high)`` overrides the range of any key of the table, in its units
    (unknown keys are refused); ``hidden_variables = ("surface_drop_mm", "tilt_deg")``. The drop
    must lie in [-8, 8] mm and the tilt in [-4, 4] deg (the fingers straddle the board), else
    ``ValueError``. A positive drop puts the real surface below the rendered one; a positive tilt
    raises its +y half. The hand starts open (9 cm), turned as above, its upper pad at least
    ``HOVER`` = 2 mm above the highest real surface the ranges allow and its lower finger below the
    board.

    ## Hidden variable and the signal that reveals it
    The camera renders the board at its nominal height whatever the real surface's drop and tilt
    (the same seed renders the same first image for every drop and tilt). Touch shows both: the
    pad's indentation appears where the real surface is met, its total (``k A_px sum(depth)``, the
    normal force by the gel's material model, ``envs.tactile``) grows with the press as above, and a
    tilt shows as an imprint deeper on the pad's uphill side (0.75 mm of height across its 14.3 mm at
    3 deg: the mean depth of the uphill half of the image exceeds the other's by about 0.27 mm,
    ``tests/envs/test_wipe_board.py``) and, pressed at a fixed height, as a force that drifts along
    the stroke (0.5 mm of height per cm of wipe at 3 deg: about 1.5 N per cm at the sliding pad's 2.8 N
    per mm). Without touch a policy can only press to a height chosen from the prior, and the tilt
    moves the surface by up to 3.6 mm along the trace: the touch-blind expert succeeds where the
    surface happens to lie in its window (in seeds 0-99, drops of -1.5 to 0.9 mm).

    The scripted expert (``envs.experts.wipe_board``) never reads the drop or the tilt: it lowers
    the pad until it feels the surface, then holds the force it reads from the indentation near its
    target while it wipes, re-estimating the surface's height every step. Fed no touch, it lowers the
    pad to the lowest surface of the prior, feels nothing, and falls back on its prior: it wipes at
    the depth for the rendered, nominal board, as the touch-blind expert does (the search's few steps
    pressed too deep, through a board it does not feel, count in the force limit's 1 s mean: a few
    points less than the touch-blind expert). Left open:
    ``proprio`` carries the press force in two small signals, as in PressToaster: the gap (the upper
    finger bears on its joint limit, about 0.24 mm per N) and the arm's tracking error (measured minus
    commanded pose, about 0.04 mm per N); and the camera sees a segment go a step after the pad has
    passed, so a policy that lowers the pad slowly while it watches the trace could find the surface's
    height without touch (it cannot see the force, so the scratch limit still binds it).

    ## Success
    Every segment erased, the coating not scratched, and the upper pad off the board (no contact
    now and no force in the last physics sub-step).

    ## Episode end
    ``terminated`` on success; truncated after 150 steps (7.5 s) by the registered ``TimeLimit``. A
    scratched board does not end the episode; it cannot succeed and earns no dense reward.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.03) + 0.2 * pressing + 0.5 * erased`` (0 once scratched; at most 0.9 before
    success), with d the distance from the upper pad's centre to the nearest segment not yet erased
    (0 when none is left), ``pressing`` 1 while the pad's force lies in [``CLEAR_FORCE``,
    ``MAX_FORCE``] and ``erased`` the fraction of segments erased.

    ## Version history
    v1: initial release (after VT-MUSE's real-robot Wipe Board task). Measured over seeds 0-99
    (noise 0.1, ``python -m recipes.blind_ceiling --tasks WipeBoard --experts full blind
    fed-blank`` at ``a136a41``): touch-blind expert 15 %, full expert 100 %, full expert fed
    ``blank_touch`` 12 %.
    """

    xml_file = "wipe_board.xml"
    workspace_low = np.array([-0.25, -0.25, 0.03])
    ranges = {
        "board_x": (-0.03, 0.03),
        "board_y": (-0.03, 0.03),
        "trace_in": (0.02, 0.045),
        "trace_y": (-0.03, 0.03),
        "hand_back": (0.04, 0.07),
        "hand_dy": (-0.03, 0.03),
        "hand_dz": (0.0, 0.03),
        "surface_drop_mm": (-6.0, 6.0),
        "tilt_deg": (-3.0, 3.0),
    }
    hidden_variables = ("surface_drop_mm", "tilt_deg")

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        for key, limit in (("surface_drop_mm", 8.0), ("tilt_deg", 4.0)):
            lo, hi = self.ranges[key]
            if not (-limit <= lo and hi <= limit):
                raise ValueError(
                    f"WipeBoard's {key} must lie in [-{limit:g}, {limit:g}] (the fingers straddle the board); "
                    f"found {(lo, hi)}: narrow config.extra[{key!r}]"
                )
        m = self.model
        self._board_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "board")
        self._surface_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "surface")
        self._trace_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "trace")
        self._surface_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "surface")
        self._segments = np.array([self._id(mujoco.mjtObj.mjOBJ_GEOM, f"trace_{i}") for i in range(N_SEGMENTS)])
        self._force_adr = int(m.sensor_adr[self._id(mujoco.mjtObj.mjOBJ_SENSOR, "wipe_force")])
        pad = self.pads["left"]
        # The face's half sizes across the finger (its x) and along it (its z), m.
        self._pad_half = (float(m.geom_size[pad.geom_id, 0]), float(m.geom_size[pad.geom_id, 2]))
        self.erased = np.zeros(N_SEGMENTS, bool)
        self.scratched = False
        self._centres = np.zeros((N_SEGMENTS, 3))  # the segments' centres this episode (static)
        self._centres_list = self._centres.tolist()
        self._n_erased, self._erased_all = 0, False
        self._normal = (0.0, 0.0, 1.0)  # the real surface's normal this episode (static)
        self._forces: list[float] = []
        self._last_pad = None  # the pad's centre and whether it erased, after the previous step

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s, m = self.sample, self.model
        m.body_pos[self._board_body] = [s["board_x"], s["board_y"], 0.0]
        tilt = math.radians(s["tilt_deg"])
        m.body_pos[self._surface_body] = [0.0, 0.0, BOARD_TOP - BOARD_HALF_THICKNESS - 1e-3 * s["surface_drop_mm"]]
        m.body_quat[self._surface_body] = [math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0]
        m.body_pos[self._trace_body] = [-BOARD_HALF[0] + s["trace_in"], s["trace_y"], BOARD_TOP + 0.0002]
        m.geom_rgba[self._segments] = TRACE_RGBA
        self._centres = self.segment_centres()
        self._centres_list = self._centres.tolist()
        self._normal = (0.0, -math.sin(tilt), math.cos(tilt))
        self.erased[:] = False
        self._n_erased, self._erased_all = 0, False
        self.scratched = False
        self._forces = []
        self._last_pad = None
        start = self._centres[0] - np.array([0.0, SEGMENT_PITCH, 0.0])
        hand = [self.free_edge_x() - s["hand_back"], start[1] + s["hand_dy"], self.hover_tcp_z() + s["hand_dz"]]
        self.set_hand_pose(hand, HAND_QUAT, MAX_GAP)

    def free_edge_x(self) -> float:
        """World x of the board's free (-x) edge."""
        return self.sample["board_x"] - BOARD_HALF[0]

    def hover_tcp_z(self) -> float:
        """Tool-centre height (m) that holds the open upper pad's face ``HOVER`` above the highest
        real surface of the prior (the rendered top less the range's lowest drop, plus what the
        largest tilt raises the board's corners): where the hand slides over the board."""
        return self.highest_surface() + HOVER - MAX_GAP / 2.0

    def highest_surface(self) -> float:
        """The highest any point of the real surface can be under the prior's ranges (m, world)."""
        drop_lo, tilt = self.ranges["surface_drop_mm"][0], max(map(abs, self.ranges["tilt_deg"]))
        return BOARD_TOP - 1e-3 * drop_lo + math.tan(math.radians(tilt)) * BOARD_HALF[1]

    def segment_centres(self) -> np.ndarray:
        """The trace's segment centres on the rendered top (m, world), (N_SEGMENTS, 3), from -y to +y."""
        s = self.sample
        y = s["board_y"] + s["trace_y"] + SEGMENT_PITCH * (np.arange(N_SEGMENTS) - (N_SEGMENTS - 1) / 2)
        x = np.full(N_SEGMENTS, self.free_edge_x() + s["trace_in"])
        return np.stack([x, y, np.full(N_SEGMENTS, BOARD_TOP)], axis=1)

    @property
    def press_force(self) -> float:
        """The upper pad's normal force on the real surface (N), after the last step's physics."""
        _, fy, fz = self.data.sensordata[self._force_adr : self._force_adr + 3].tolist()
        _, ny, nz = self._normal  # (the surface turns about x only)
        return max(0.0, -(fy * ny + fz * nz))

    def _update_wipe(self) -> None:
        """Erase what the pad's face swept in the last step if it pressed hard enough at both ends;
        latch ``scratched`` when the force, averaged over ``FORCE_WINDOW`` steps, exceeds ``MAX_FORCE``."""
        # (A few scalars a step: Python floats are cheaper here than NumPy's calls.)
        force = self.press_force
        self._forces = (self._forces + [force])[-FORCE_WINDOW:]
        if not self.scratched and sum(self._forces) / FORCE_WINDOW > MAX_FORCE:
            self.scratched = True
        pad = self.pads["left"].geom_id
        centre, pressing = self.data.geom_xpos[pad].tolist(), force >= CLEAR_FORCE
        if pressing and self._last_pad is not None and self._last_pad[1] and not self._erased_all:
            m = self.data.geom_xmat[pad].tolist()
            (sx, sy, sz), (cx, cy, cz) = self._last_pad[0], centre
            # The face's axes in the world: x (across the finger) and z (along it), with their half sizes.
            axes = ((m[0], m[3], m[6], self._pad_half[0]), (m[2], m[5], m[8], self._pad_half[1]))
            for k, (x, y, z) in enumerate(self._centres_list):
                if self.erased[k]:
                    continue
                # The face covers the segment's centre at t in [0, 1] where |rel - t move| <= half on both axes.
                low, high = 0.0, 1.0
                for ax, ay, az, half in axes:
                    rel = (x - sx) * ax + (y - sy) * ay + (z - sz) * az
                    d = (cx - sx) * ax + (cy - sy) * ay + (cz - sz) * az
                    if abs(d) < 1e-9:
                        if abs(rel) > half:
                            high = -1.0
                        continue
                    t0, t1 = (rel - half) / d, (rel + half) / d
                    low, high = max(low, min(t0, t1)), min(high, max(t0, t1))
                if low <= high:
                    self.erased[k] = True
                    self.model.geom_rgba[self._segments[k], 3] = 0.0
                    self._n_erased += 1
            self._erased_all = self._n_erased == N_SEGMENTS
        self._last_pad = (centre, pressing)

    def _on_board(self) -> bool:
        """Whether the upper pad touches the real surface now or pressed it in the last physics sub-step."""
        return self.press_force > 0.0 or self.pads_touching({self._surface_geom})[0]

    def _is_success(self) -> bool:
        # Called once per step right after the physics (and at reset): the wipe is updated first.
        self._update_wipe()
        return not self.scratched and self._erased_all and not self._on_board()

    def _dense_reward(self) -> float:
        if self.scratched:
            return 0.0
        left = self._centres[~self.erased]
        pad = self.data.geom_xpos[self.pads["left"].geom_id]
        reach = math.exp(-float(np.linalg.norm(left - pad, axis=1).min()) / 0.03) if len(left) else 1.0
        pressing = 1.0 if CLEAR_FORCE <= self.press_force <= MAX_FORCE else 0.0
        return float(0.2 * reach + 0.2 * pressing + 0.5 * self.erased.mean())

    def privileged_state(self) -> dict:
        """What the camera sees: the rendered board's position, the trace's segment centres and which
        of them are erased. Never the real surface's drop or tilt, nor the force."""
        return {
            "board_pos": self.data.xpos[self._board_body].copy(),
            "free_edge_x": np.array([self.free_edge_x()]),
            "segments": self._centres.copy(),
            "erased": self.erased.copy(),
        }
