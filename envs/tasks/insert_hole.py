"""Insert Hole: push a held peg into a tight bore whose tilt only touch can reveal."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import quat_to_mat
from envs.tasks.held_rod import grasp_axial, in_hand_angle

PEG_RADIUS = 0.008  # m
PEG_HALF_LENGTH = 0.050  # m, centre to tip (capsule: 42 mm cylinder half length + 8 mm cap)
BORE_HALF_WIDTH = 0.009  # m, inner half width of the square bore (1 mm clearance)
BORE_LENGTH = 0.050  # m, entry centre to floor along the axis
HOUSING_TOP = 0.070  # m, height of the housing's top face (fixture frame)
ENTRY_BELOW_TOP = 0.008  # m, the entry centre E (tilt pivot) lies this far below the top face
GRASP_FROM_CENTRE = 0.030  # m, nominal distance from the peg's centre up to the tool centre point


# Success and grasp thresholds.
MAX_LATERAL = 0.005  # m, tip distance from the bore axis
MIN_DEPTH = 0.030  # m, tip depth along the bore axis below the entry centre
MAX_MISALIGN_DEG = 2.5  # largest angle between the peg axis and the bore axis
MIN_ALIGN = float(np.cos(np.radians(MAX_MISALIGN_DEG)))  # peg axis . bore axis
MAX_TURN_DEG = 6.0  # largest in-hand turn of the peg (about the pads' normal) before it counts as jammed
_MAX_TURN = float(np.radians(MAX_TURN_DEG))  # rad
MAX_AXIAL_SLIP = 0.005  # m, largest in-hand slip of the peg along its axis before it counts as jammed


class InsertHoleEnv(VisuoTactileEnv):
    """Insert a held peg into a tight square bore whose tilt the camera cannot see (after UniVTAC's Insert Hole).

    ## Description
    The episode starts with a peg (a capsule: radius 8 mm, length 10 cm) already held between the
    gel pads, pointing down along the hand's -z, above a housing on the table. The housing is a
    level block (9 x 7 x 7 cm) with a dark 32 x 24 mm square on its top face. Inside it is a square
    bore (inner half width 9 mm, so 1 mm of clearance around the peg; walls from 10 mm to 55 mm
    below the entry centre along the axis, closed at the bottom) whose axis is tilted about the
    world y axis (the pads' normal) by the hidden angle ``tilt``, pivoting about the entry centre E,
    8 mm below the top face at the centre of the square. Level top plates (12 mm thick, with a
    31 x 23 mm opening), level lower plates and a flange around the bore's mouth close the housing,
    so that the only way down is the bore. All of it is hidden collision geometry (group 3): the
    camera sees the same housing whatever the tilt. The peg must be pushed at least 3 cm deep along
    the bore's axis, aligned with it within 2.5°, without jamming it in the grasp: the gel grasp is
    compliant, so a peg pushed against a wall turns (about the pads' normal) or slides in the
    fingers instead of pushing the stiff arm off its target; once it has turned more than 6° or
    slid more than 5 mm since the start it counts as jammed for the rest of the episode.

    ## Action and observation
    As in ``envs.base`` (7-d action moving the commanded pose; ``rgb``, tactile images,
    indentation maps and shear fields, 22-d ``proprio``); nothing task-specific. The gripper
    command should stay closed (+1): a lower command loosens the grip, and below about +0.66 the
    gap servo's target is wider than the peg's 16 mm diameter and the peg drops.

    ## Starting state (uniform distributions; ``ranges`` key in brackets)
    | variable | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | bore tilt about world y, + leans the bore towards -x (``tilt``) | ±0.5236 (±30°) | rad | **no** | touch (below) |
    | housing x (``fixture_x``) | ±0.04 | m | yes | camera |
    | housing y (``fixture_y``) | ±0.03 | m | yes | camera |
    | hand x relative to E (``hand_dx``) | ±0.03 | m | yes | camera, proprio |
    | hand y relative to E (``hand_dy``) | ±0.03 | m | yes | camera, proprio |
    | peg tip above the housing top (``height``) | 0.03-0.06 | m | yes | camera, proprio |
    | peg shift along its axis in the grasp (``grasp_offset``) | ±0.005 | m | yes, at the start (the peg is in the air) | camera |

    ``config.extra[key] = (low, high)`` overrides the range of any key of the table, in its units;
    ``hidden_variables = ("tilt",)``. The hand starts pointing straight down (identity quaternion,
    fingers closing along world y), the peg vertical with its centre 30 mm (minus the grasp offset)
    below the tool centre point and the fingers closed on it (command +1); the 100 settle steps
    let the grip come to rest, so the peg's imprint (a band along each pad) is in the first
    observation.

    ## Hidden variable and the signal that reveals it
    The tilt is invisible in ``rgb`` (the bore is hidden geometry; the same seed renders the same
    first image for every tilt). Touch reveals it: lowered vertically through the opening, the
    peg meets the bore's wall on the side the bore leans away from (for |tilt| above about 5°,
    14-18 mm below E at 10-30°), which pushes the tip towards the bore's lean and turns the peg in
    the grasp about the pads' normal: the band imprinted on both pads rotates in the image, with
    the sign of the tilt (the band's centre moves towards larger columns towards the palm for a
    positive tilt), at a rate per mm of descent that grows with the tilt (about tan(tilt) / 80 mm,
    the tip's distance from the grasp: 0.13°/mm at 10°, 0.25°/mm at 20°); a peg pushed on against
    the wall also slides in the grasp, which the shear fields ``tactile_shear_*`` show (the gel
    under the band moves with the peg) while the camera sees nothing move. The turn of the peg is
    in-hand; the hand itself does not move (counterfactual: the full expert's actions at -30°
    replayed at +30°, seeds 0-4: the same first image, hand within 0.6 mm and 0.04° of the -30°
    run throughout, tactile depth maps differing by up to 0.6 mm).

    ## Success
    All of, on the current state: the tip's distance from the bore axis < 5 mm; the tip's depth
    along the axis below E > 3 cm; peg axis · bore axis > cos 2.5°; the peg held: both pads touch it
    and it has not jammed (turned > 6° about the pads' normal or slid > 5 mm along its axis in the
    grasp since the start, at any step so far).

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``, or
    when the simulation diverges (base). A jam does not end the episode, but no later step can
    succeed.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.99 * held * (0.3 * (1 - tanh(50 * lateral)) + 0.3 * clip((align - 0.8) / (cos 2.5° - 0.8), 0, 1)
    + 0.4 * clip(depth / 0.03, 0, 1))``, 1.0 on success; ``lateral`` is the tip's distance from
    the bore axis (m), ``align`` = peg axis · bore axis, ``depth`` the tip's depth along the axis
    below E (m), ``held`` 1 while the peg is held as in the success criterion, else 0.

    ## Privileged state
    ``privileged_state()``: ``housing_pos``, ``entry_pos`` (E, from the housing's pose), and, at
    reset, ``peg_tip``, ``peg_axis`` and ``peg_tip_in_hand`` are what the camera sees; the expert
    reads ``entry_pos`` and ``peg_tip_in_hand`` at reset only. ``tilt``, ``bore_axis``,
    ``peg_axis_in_hand``, ``peg_housing_contact``, ``lateral``, ``depth``, ``align``, ``turn``,
    ``slip``, ``jammed`` and ``held`` are for tests, rewards and diagnostics: they are hidden or,
    once the peg is in the housing, caused by the hidden tilt; no expert may read them.

    ## Measured (seeds 0-99, default config, expert noise 0.1)
    Touch-blind expert (``touch=False``: insert straight down, the prior's mean tilt; it succeeds
    while |tilt| is below about 6°, where the compliant grasp lets the bore align the peg): 20 %.
    Full expert (probe, estimate the tilt from the felt turn rate, retreat, insert along the
    estimate and follow the felt turn, ``envs.experts.insert_hole``): 99 %. The full expert fed
    ``envs.blank_touch(obs)`` acts as the blind one (nothing felt reads as the prior): 20 %.
    Speed: ``BENCHMARKS.md``, "Environment step" (``benchmarks/env_step.py``).

    ## Version history
    v0: initial release (bore clearance 2.5 mm, alignment within 8.1°, turning in the hand allowed).
    v1: position-controlled arm; randomisation as data (``ranges``, hidden ``tilt``); bore clearance
    1 mm (was 2.5), alignment within 2.5° (was 8.1°), and a latched jam (in-hand turn > 6° or
    slip > 5 mm; v0 allowed any turn and 10 mm of slip) so that a wrong push cannot be retried;
    lateral limit 5 mm (was 10). The expert reads touch from the observation only (v0 read the
    bore's axis). Measured over seeds 0-99: touch-blind 20 % (v0: about 35 %), full expert 99 %.
    """

    xml_file = "insert_hole.xml"
    settle_steps = 100
    ranges = {
        "tilt": (-np.radians(30.0), np.radians(30.0)),
        "fixture_x": (-0.04, 0.04),
        "fixture_y": (-0.03, 0.03),
        "hand_dx": (-0.03, 0.03),
        "hand_dy": (-0.03, 0.03),
        "height": (0.03, 0.06),
        "grasp_offset": (-0.005, 0.005),
    }
    hidden_variables = ("tilt",)

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config=config, render_mode=render_mode, **overrides)
        self._fixture_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "fixture")
        self._bore_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "bore")
        self._peg_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "peg")
        self._peg_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "peg")
        peg_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "peg")
        self._peg_qpos = self.model.jnt_qposadr[peg_joint]
        self._peg_qvel = self.model.jnt_dofadr[peg_joint]
        self._fixture_geoms = set(
            np.flatnonzero(
                np.isin(self.model.geom_bodyid, [self._fixture_body, self._bore_body]) & (self.model.geom_contype > 0)
            ).tolist()
        )
        self.tilt = 0.0
        self._grasp_ref = GRASP_FROM_CENTRE  # m, peg centre to tool centre point along the axis, as grasped
        self._turn_ref = 0.0  # rad, in-hand angle as grasped
        self.jammed = False

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s = self.sample
        self.tilt = s["tilt"]
        fixture_xy = np.array([s["fixture_x"], s["fixture_y"]])
        offset = np.array([s["hand_dx"], s["hand_dy"]])
        height, grasp = s["height"], s["grasp_offset"]

        self.model.body_pos[self._fixture_body] = [fixture_xy[0], fixture_xy[1], 0.0]
        self.model.body_quat[self._bore_body] = [np.cos(self.tilt / 2.0), 0.0, np.sin(self.tilt / 2.0), 0.0]

        tip_z = HOUSING_TOP + height
        centre_below_tcp = GRASP_FROM_CENTRE - grasp
        hand_pos = np.array([*(fixture_xy + offset), tip_z + PEG_HALF_LENGTH + centre_below_tcp])
        self.set_hand_pose(hand_pos, np.array([1.0, 0.0, 0.0, 0.0]), gap=2.0 * PEG_RADIUS - 0.0016)
        self.data.ctrl[self._finger_act] = 0.0005  # closed (+1), as the first action will command
        q = self._peg_qpos
        self.data.qpos[q : q + 3] = hand_pos - [0.0, 0.0, centre_below_tcp]
        self.data.qpos[q + 3 : q + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[self._peg_qvel : self._peg_qvel + 6] = 0.0
        self.jammed = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._grasp_ref, self._turn_ref, self.jammed = GRASP_FROM_CENTRE, 0.0, False
        obs, info = super().reset(seed=seed, options=options)
        # The grasp after settling is the reference for in-hand slip and turn.
        peg_axis = self.peg_axis
        self._grasp_ref = grasp_axial(self.hand_pos, self.data.xpos[self._peg_body], peg_axis)
        self._turn_ref, self.jammed = in_hand_angle(self.hand_quat, peg_axis), False
        return obs, info

    def _is_success(self) -> bool:
        # Called by the base once per step, on the state after the physics: the jam latches here.
        # (``_measures``' quantities one test at a time, the depth first: most steps fail on it.)
        peg_axis = self.peg_axis
        signed_turn, signed_slip = self._in_hand(peg_axis)
        self.jammed = self.jammed or abs(signed_turn) > _MAX_TURN or abs(signed_slip) > MAX_AXIAL_SLIP
        if self.jammed:
            return False
        axis = self.bore_axis
        rel, depth = self._tip(peg_axis, axis)
        return bool(
            depth > MIN_DEPTH
            and self._lateral(rel, depth, axis) < MAX_LATERAL
            and float(peg_axis @ axis) > MIN_ALIGN
            and all(self.pads_touching({self._peg_geom}))
        )

    def _dense_reward(self) -> float:
        s = self._measures()
        if not self._held(s):
            return 0.0
        shaped = (
            0.3 * (1.0 - np.tanh(50.0 * s["lateral"]))
            + 0.3 * np.clip((s["align"] - 0.8) / (MIN_ALIGN - 0.8), 0.0, 1.0)
            + 0.4 * np.clip(s["depth"] / MIN_DEPTH, 0.0, 1.0)
        )
        return float(0.99 * shaped)

    def privileged_state(self) -> dict:
        """See the docstring's "Privileged state": the first four keys are what the camera sees."""
        s = self._measures()
        hand_rot = quat_to_mat(self.hand_quat)
        return {
            # What the camera sees (the expert reads the peg's keys only at reset, in the air).
            "housing_pos": self.data.xpos[self._fixture_body].copy(),
            "entry_pos": self.data.xpos[self._fixture_body] + [0.0, 0.0, HOUSING_TOP - ENTRY_BELOW_TOP],
            "peg_tip": self.peg_tip,
            "peg_axis": self.peg_axis,
            "peg_tip_in_hand": hand_rot.T @ (self.peg_tip - self.hand_pos),
            # Hidden, or caused by the hidden tilt once the peg is in the housing: tests and rewards only.
            "tilt": np.array([self.tilt]),
            "bore_axis": self.bore_axis,
            "peg_axis_in_hand": hand_rot.T @ self.peg_axis,
            "peg_housing_contact": np.array([float(self._touches(self._fixture_geoms))]),
            "lateral": np.array([s["lateral"]]),
            "depth": np.array([s["depth"]]),
            "align": np.array([s["align"]]),
            "turn": np.array([s["signed_turn"]]),
            "slip": np.array([s["signed_slip"]]),
            "jammed": np.array([float(self.jammed)]),
            "held": np.array([float(self._held(s))]),
        }

    # ----------------------------------------------------------------- geometry
    @property
    def entry_pos(self) -> np.ndarray:
        """The entry centre E (tilt pivot), world frame."""
        return self.data.xpos[self._bore_body].copy()

    @property
    def bore_axis(self) -> np.ndarray:
        """Unit vector along the bore, pointing into it (down)."""
        return -self.data.xmat[self._bore_body, 2::3]  # the rotation's third column

    @property
    def peg_axis(self) -> np.ndarray:
        """Unit vector along the peg, from its centre towards its tip."""
        return -self.data.xmat[self._peg_body, 2::3]  # the rotation's third column

    @property
    def peg_tip(self) -> np.ndarray:
        return self.data.xpos[self._peg_body] + PEG_HALF_LENGTH * self.peg_axis

    def _touches(self, geoms) -> bool:
        return not self.contact_partners({self._peg_geom}).isdisjoint(geoms)

    def _held(self, s: dict) -> bool:
        return s["pads"] and not self.jammed

    def _tip(self, peg_axis: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, float]:
        """The peg tip relative to the entry centre (m, world) and its depth along the bore ``axis``."""
        rel = self.data.xpos[self._peg_body] + PEG_HALF_LENGTH * peg_axis - self.data.xpos[self._bore_body]  # peg_tip - entry_pos
        return rel, float(rel @ axis)

    @staticmethod
    def _lateral(rel: np.ndarray, depth: float, axis: np.ndarray) -> float:
        """The tip's distance (m) from the bore axis."""
        off_axis = rel - depth * axis
        return math.sqrt(off_axis.dot(off_axis))  # np.linalg.norm's value, without its overhead

    def _in_hand(self, peg_axis: np.ndarray) -> tuple[float, float]:
        """The peg's signed in-hand turn (rad) and slip (m) since the grasp at reset."""
        q = self._hand_qpos
        signed_turn = in_hand_angle(self.data.qpos[q + 3 : q + 7], peg_axis) - self._turn_ref
        signed_slip = grasp_axial(self.data.qpos[q : q + 3], self.data.xpos[self._peg_body], peg_axis) - self._grasp_ref
        return signed_turn, signed_slip

    def _measures(self) -> dict:
        # (Each quantity once: the values of the properties, with fewer NumPy calls.)
        axis, peg_axis = self.bore_axis, self.peg_axis
        rel, depth = self._tip(peg_axis, axis)
        signed_turn, signed_slip = self._in_hand(peg_axis)
        return {
            "depth": depth,
            "lateral": self._lateral(rel, depth, axis),
            "align": float(peg_axis @ axis),
            "pads": all(self.pads_touching({self._peg_geom})),
            "signed_turn": signed_turn,
            "turn": abs(signed_turn),
            "signed_slip": signed_slip,
            "slip": abs(signed_slip),
        }
