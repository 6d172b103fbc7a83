"""Insert Tube: pass a held tube through a visible slot into a socket below it whose position only touch reveals."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import quat_to_mat
from envs.tasks.held_rod import grasp_axial, in_hand_angle

TUBE_RADIUS = 0.006  # m
TUBE_HALF_LENGTH = 0.050  # m, centre to tip (capsule: 44 mm cylinder half length + 6 mm cap)
GRASP_FROM_CENTRE = 0.020  # m, nominal distance from the tube's centre up to the tool centre point
BOARD_TOP = 0.030  # m, the top of the board that carries the socket (stand frame)
COLLAR_TOP = 0.040  # m, the top of the socket's walls (stand frame)
COLLAR_HALF = 0.010  # m, outer half width of the socket's walls
PLATE_TOP = 0.070  # m, the top plate's top face (stand frame)
#: Largest |socket offset| (m): the board (half length 87 mm) must cover the slot (half length 60 mm),
#: and a sweep must start behind the rim (collar half width, tube radius, the expert's 4 mm run-up)
#: inside the slot.
MAX_SOCKET_DX = 0.027

# Success and jam thresholds.
MAX_LATERAL = 0.002  # m, tip distance from the bore's axis
MIN_DEPTH = 0.016  # m, tip depth below the collar's top (the board is 10 mm below it, the bore's floor 22 mm)
MAX_TURN_DEG = 8.0  # largest in-hand turn of the tube (about the pads' normal) before it counts as jammed
_MAX_TURN = math.radians(MAX_TURN_DEG)
MAX_AXIAL_SLIP = 0.005  # m, largest in-hand slip of the tube along its axis before it counts as jammed


class InsertTubeEnv(VisuoTactileEnv):
    """Insert a held tube through a visible slot into a socket below it at an offset only touch reveals.

    ## Description
    The episode starts with a tube (a capsule: radius 6 mm, length 10 cm, 20 g) already held
    between the gel pads, pointing down along the hand's -z, its tip 70 mm below the tool centre
    point, above a stand on the table. The stand is an opaque box (23 x 6 x 7 cm) whose top plate
    (6 mm thick) has the first hole: a slot 120 mm long along world x and 14 mm wide (1 mm of
    clearance on each side of the tube), drawn dark on the top face, which the camera sees. Inside
    the stand, below the slot, the second hole: a socket on a board (its top 30 mm above the
    table) that fills the stand under the slot, a square bore (inner half width 7 mm, 1 mm of
    clearance around the tube) whose walls (3 mm thick, so 20 mm square outside) rise 10 mm above
    the board, a collar, and go on 12 mm into it, to the bore's floor. The socket sits on the
    slot's centre line at the hidden offset ``socket_dx`` along the slot. The board, the socket and
    the top plate are collision geometry of group 3: the camera sees the same stand whatever the
    offset. The tube must go through the slot and at least 16 mm into the socket's bore (below the
    collar's top), within 2 mm of its axis, without jamming in the grasp: the gel grasp is
    compliant, so a tube pushed onto the collar's top or the board slides in the fingers (the arm
    is stiffer than the grasp), and one pushed sideways turns in them (about the pads' normal);
    once it has turned more than 8° or slid more than 5 mm since the start it counts as jammed for
    the rest of the episode. The board lies 10 mm below the collar's top, so any push deep enough
    to succeed that misses the bore slides the tube at least 6 mm into the hand: it jams.

    ## Action and observation
    As in ``envs.base`` (7-d action moving the commanded pose; ``rgb``, tactile images,
    indentation maps and shear fields, 22-d ``proprio``); nothing task-specific. The gripper
    command should stay closed (+1): a lower command loosens the grip, and the tube drops once the
    gap servo's target is wider than its 12 mm diameter.

    ## Starting state (uniform distributions, drawn in this order; ``ranges`` key in brackets)
    | variable | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | stand x (``stand_x``) | ±0.03 | m | yes | camera |
    | stand y (``stand_y``) | ±0.03 | m | yes | camera |
    | hand x relative to the slot's centre (``hand_dx``) | ±0.02 | m | yes | camera, proprio |
    | hand y relative to the slot's centre (``hand_dy``) | ±0.02 | m | yes | camera, proprio |
    | tube tip above the top plate (``height``) | 0.02-0.05 | m | yes | camera, proprio |
    | **socket offset along the slot** (``socket_dx``) | ±0.025 | m | **no** (hidden geoms) | touch, see below |

    ``config.extra[key] = (low, high)`` overrides the range of any key of the table, in its units;
    ``hidden_variables = ("socket_dx",)``. The socket offset must lie within ±27 mm (the board must
    cover the slot, and a sweep start behind the rim inside the slot), else ``ValueError``. The hand
    starts pointing straight down (identity quaternion, fingers closing along world y, so the pads'
    x is world x), the tube vertical with its centre 20 mm below the tool centre point and the
    fingers closed on it (command +1); the 100 settle steps let the grip come to rest, so the tube's
    imprint (a band along each pad) is in the first observation.

    ## Hidden variable and the signal that reveals it
    The offset is invisible in ``rgb`` (the same seed renders the same first image for every
    offset). Touch reveals it: the tube lowered through the slot with its tip below the collar's
    top and swept along the slot is free (its imprint does not move: under the collection's action
    noise its band turns by at most about 0.25°) until the tip meets the collar's outer wall, the
    rim. There the tip stops while the hand moves on, so the tube turns in the grasp about the
    pads' normal: the band imprinted on both pads rotates in the image, about 0.9° per mm of the
    hand's travel (the tip 70 mm below the grasp), and the shear fields' x component
    (``tactile_shear_*[..., 0]``) moves with it (``tests/envs/test_insert_tube.py``). The tip's
    position at that moment, from the hand's pose and the felt turn, is the rim's, 16 mm (the
    collar's half width and the tube's radius) short of the bore's axis. The hand itself does not
    move off its path (the arm is stiff; the turn is in-hand).

    Without touch, a policy can only insert at a position chosen from the prior, once: lowered straight
    down, the tube's rounded tip slides into the bore over the rim's inner edge when it starts within
    about 5 mm of the axis (the compliant grasp turns it in: the blind expert succeeded for every offset
    below 5.4 mm and for none above 6.2 mm over seeds 0-99); from further off it lands on the collar's
    top or the board and slides into the hand until it jams, so a miss cannot be retried elsewhere; a
    blind sweep would drive the tube into the rim until it jams. Left open: ``proprio`` carries the
    rim's and a blocked push's load only in the arm's tracking error (measured minus commanded pose),
    which the action noise dominates (over 6 expert episodes: median 1.0 mm with the tube free, at most
    3.9 mm; 1.1 mm against the rim, 0.8 mm pushing onto the collar or the board, at most 2.1 mm in
    contact); a policy that resolves it could feel the rim without touch.

    ## Success
    All of, on the current state: the tip's distance from the bore's axis < 2 mm; the tip more
    than 16 mm below the collar's top; the tube held: both pads touch it and it has not jammed
    (turned > 8° about the pads' normal or slid > 5 mm along its axis in the grasp since the start,
    at any step so far).

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``, or
    when the simulation diverges (base). A jam does not end the episode, but no later step can
    succeed.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.99 * held * (1 - tanh(50 * lateral)) * (0.4 + 0.6 * clip(depth / 0.016, 0, 1))``, 1.0 on
    success; ``lateral`` is the tip's horizontal distance from the bore's axis (m), ``depth`` the
    tip's depth below the collar's top (m), ``held`` 1 while the tube is held as in the success
    criterion, else 0.

    ## Privileged state
    ``privileged_state()``: ``stand_pos``, ``slot_centre`` (from the stand's pose) and, at reset,
    ``tube_tip_in_hand`` are what the camera sees; the expert reads ``slot_centre`` and
    ``tube_tip_in_hand`` at reset only. ``socket_dx``, ``bore_top``, ``tube_tip``, ``rim_contact``,
    ``lateral``, ``depth``, ``turn``, ``slip``, ``jammed`` and ``held`` are for tests, rewards and
    diagnostics: they are hidden or, once the tube is in the stand, caused by the hidden offset; no
    expert may read them.

    ## Measured (seeds 0-99, default config, expert noise 0.1)
    Touch-blind expert (``touch=False``: insert straight down at the prior's mean offset, 0): 20 %.
    Full expert (through the slot at its -x end, sweep along +x until the felt turn says the tip is
    on the rim, lift, insert 16 mm further on, ``envs.experts.insert_tube``): 100 %. The full expert
    fed ``envs.blank_touch(obs)`` feels no band, so it acts as the blind one: 20 %. Speed:
    ``BENCHMARKS.md``, "Environment step" (``benchmarks/env_step.py``).

    ## Version history
    v1: initial release (after VT-MUSE's real-robot Insert Tube task: two holes, one seen, one
    felt). Measured over seeds 0-99 (noise 0.1, ``python -m recipes.blind_ceiling --tasks
    InsertTube --experts full blind fed-blank`` at ``47e0fad``): touch-blind expert 20 %, full
    expert 100 %, full expert fed ``blank_touch`` 20 %.
    """

    xml_file = "insert_tube.xml"
    settle_steps = 100
    ranges = {
        "stand_x": (-0.03, 0.03),
        "stand_y": (-0.03, 0.03),
        "hand_dx": (-0.02, 0.02),
        "hand_dy": (-0.02, 0.02),
        "height": (0.02, 0.05),
        "socket_dx": (-0.025, 0.025),
    }
    hidden_variables = ("socket_dx",)

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config=config, render_mode=render_mode, **overrides)
        lo, hi = self.ranges["socket_dx"]
        if not (-MAX_SOCKET_DX <= lo and hi <= MAX_SOCKET_DX):
            raise ValueError(
                f"InsertTube's socket_dx must lie in [-{MAX_SOCKET_DX}, {MAX_SOCKET_DX}] m (the board must cover "
                f"the slot, and a sweep start behind the rim inside it); "
                f"found {(lo, hi)}: narrow config.extra['socket_dx']"
            )
        self._stand_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "stand")
        self._socket_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "socket")
        self._tube_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "tube")
        self._tube_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "tube")
        joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "tube")
        self._tube_qpos = self.model.jnt_qposadr[joint]
        self._tube_qvel = self.model.jnt_dofadr[joint]
        self._socket_geoms = set(np.flatnonzero(self.model.geom_bodyid == self._socket_body).tolist())
        self._grasp_ref = GRASP_FROM_CENTRE
        self._turn_ref = 0.0
        self.jammed = False

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s = self.sample
        stand = np.array([s["stand_x"], s["stand_y"], 0.0])
        self.model.body_pos[self._stand_body] = stand
        self.model.body_pos[self._socket_body] = [s["socket_dx"], 0.0, BOARD_TOP]
        tip_z = PLATE_TOP + s["height"]
        hand_z = tip_z + TUBE_HALF_LENGTH + GRASP_FROM_CENTRE
        hand = np.array([stand[0] + s["hand_dx"], stand[1] + s["hand_dy"], hand_z])
        self.set_hand_pose(hand, np.array([1.0, 0.0, 0.0, 0.0]), gap=2.0 * TUBE_RADIUS - 0.0016)
        self.data.ctrl[self._finger_act] = 0.0005  # closed (+1), as the first action will command
        q = self._tube_qpos
        self.data.qpos[q : q + 3] = hand - [0.0, 0.0, GRASP_FROM_CENTRE]
        self.data.qpos[q + 3 : q + 7] = [1.0, 0.0, 0.0, 0.0]
        self.data.qvel[self._tube_qvel : self._tube_qvel + 6] = 0.0
        self.jammed = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._grasp_ref, self._turn_ref, self.jammed = GRASP_FROM_CENTRE, 0.0, False
        obs, info = super().reset(seed=seed, options=options)
        axis = self.tube_axis
        self._grasp_ref = grasp_axial(self.hand_pos, self.data.xpos[self._tube_body], axis)
        self._turn_ref = in_hand_angle(self.hand_quat, axis)
        return obs, info

    def _is_success(self) -> bool:
        s = self._measures()
        self.jammed = self.jammed or s["turn"] > _MAX_TURN or s["slip"] > MAX_AXIAL_SLIP
        return bool(self._held(s) and s["lateral"] < MAX_LATERAL and s["depth"] > MIN_DEPTH)

    def _dense_reward(self) -> float:
        s = self._measures()
        if not self._held(s):
            return 0.0
        near = 1.0 - math.tanh(50.0 * s["lateral"])
        return float(0.99 * near * (0.4 + 0.6 * min(max(s["depth"] / MIN_DEPTH, 0.0), 1.0)))

    def privileged_state(self) -> dict:
        """The first three keys are what the camera sees; the rest are for tests, rewards and diagnostics."""
        s = self._measures()
        stand = self.data.xpos[self._stand_body].copy()
        return {
            "stand_pos": stand,
            "slot_centre": stand + [0.0, 0.0, PLATE_TOP],
            "tube_tip_in_hand": quat_to_mat(self.hand_quat).T @ (self.tube_tip - self.hand_pos),
            # Hidden, or caused by the hidden offset once the tube is in the stand: tests and rewards only.
            "socket_dx": np.array([self.sample["socket_dx"]]),
            "bore_top": self.bore_top,
            "tube_tip": self.tube_tip,
            "rim_contact": np.array([float(self._touches(self._socket_geoms))]),
            "lateral": np.array([s["lateral"]]),
            "depth": np.array([s["depth"]]),
            "turn": np.array([s["signed_turn"]]),
            "slip": np.array([s["signed_slip"]]),
            "jammed": np.array([float(self.jammed)]),
            "held": np.array([float(self._held(s))]),
        }

    # ----------------------------------------------------------------- geometry
    @property
    def bore_top(self) -> np.ndarray:
        """The centre of the socket's mouth (its bore's axis at the collar's top), world frame."""
        return self.data.xpos[self._socket_body] + [0.0, 0.0, COLLAR_TOP - BOARD_TOP]

    @property
    def tube_axis(self) -> np.ndarray:
        """Unit vector along the tube, from its centre towards its tip."""
        return -self.data.xmat[self._tube_body, 2::3]  # the rotation's third column

    @property
    def tube_tip(self) -> np.ndarray:
        return self.data.xpos[self._tube_body] + TUBE_HALF_LENGTH * self.tube_axis

    def _touches(self, geoms) -> bool:
        return not self.contact_partners({self._tube_geom}).isdisjoint(geoms)

    def _held(self, s: dict) -> bool:
        return s["pads"] and not self.jammed

    def _measures(self) -> dict:
        axis = self.tube_axis
        centre = self.data.xpos[self._tube_body]
        rel = centre + TUBE_HALF_LENGTH * axis - self.bore_top
        signed_turn = in_hand_angle(self.hand_quat, axis) - self._turn_ref
        signed_slip = grasp_axial(self.hand_pos, centre, axis) - self._grasp_ref
        return {
            "depth": float(-rel[2]),
            "lateral": math.hypot(rel[0], rel[1]),
            "pads": all(self.pads_touching({self._tube_geom})),
            "signed_turn": signed_turn,
            "turn": abs(signed_turn),
            "signed_slip": signed_slip,
            "slip": abs(signed_slip),
        }
