"""InsertHDMI: align a connector held at an unknown in-hand angle and insert it into a hidden slot (after UniVTAC)."""

from __future__ import annotations

import math
import mujoco
import numpy as np

from envs.base import MIN_HALF_GAP, VisuoTactileEnv
from envs.rotations import quat_mul, quat_to_mat, rotvec_to_quat

DEG = np.pi / 180.0

#: Nominal (x, y) of the slot's axis, m; the socket is placed around it.
SOCKET_NOMINAL = np.array([0.0, 0.02])
#: Height of the socket's top face (the slot's mouth) above the table, m.
SOCKET_TOP = 0.025
#: Half sizes of the slot (x, y), m: 1 mm clearance per side around the plug's tip.
SLOT_HALF = np.array([0.011, 0.005])
#: The panel cutout's half sizes (x, y), m: larger than the slot's mouth at any offset.
CUTOUT_HALF = np.array([0.018, 0.012])
#: The plug's tip (its leading face's centre) in the plug frame, m.
TIP_LOCAL = np.array([0.0, 0.0, -0.046])
#: Half thickness of the cable housing between the pads (plug y), m.
HOUSING_HALF_Y = 0.010
#: Insertion depth of the tip below the socket's top face for success, m.
DEPTH_SUCCESS = 0.015
#: Largest horizontal distance of the tip from the slot's axis for success, m.
XY_SUCCESS = 0.005
#: Largest tilt of the plug's axis from vertical for success, rad.
TILT_SUCCESS = 15.0 * DEG
#: Largest |grasp angle| (rad) and |socket offset| per axis (m) of the default ranges.
GRASP_ANGLE_MAX = 10.0 * DEG
SOCKET_OFFSET_MAX = 0.005


class InsertHDMIEnv(VisuoTactileEnv):
    """Insert a flat connector, held at an unknown in-hand angle, into a slot at an unknown offset.

    ## Description
    A plug (an HDMI-like connector, 8 g) is already held between the gel pads at the start:
    its cable housing (8 mm wide along the hand's x, 20 mm thick between the pads, 18 mm long) is
    pinched by the closed gripper, its lower end 3.3 mm above the pads' lower edge (inside the
    pads' active area), its upper end beyond it. The flat tip (20 x 8 mm cross-section, 30 mm long) is
    rigidly part of the plug 10 mm below the housing (the neck between them has no geometry: it
    would lie in the pads' ray range), its leading face 46 mm below the tool centre point. The plug is turned in the hand about
    the pads' normal (the hand's y axis) by an unknown grasp angle, so its insertion axis is tilted
    in the hand's x-z plane. A panel (80 x 56 mm, 25 mm tall) stands on the table with a 36 x 24 mm
    cutout centred on the nominal slot axis (0, 0.02) m; inside the cutout, behind it, a receptacle
    with a vertical 22 x 10 mm slot, 25 mm deep (1 mm clearance per side, a 2 mm x 45° chamfer at
    the mouth; the slot's long side along world x), its top face flush with the panel's, is mounted
    at an unknown offset (as a board connector behind a panel opening). The plug must be turned
    upright, brought over the slot and pushed in at least 15 mm. Contacts are MuJoCo's: a tilted or
    offset tip stops on the receptacle's face or chamfer, or jams between the walls, and the plug
    then slides into the hand (the grasp holds about 23 N along the plug; the arm pushes harder).

    ## What the camera sees
    Nothing that depends on a hidden variable (``rgb`` at reset is identical for every value):
    the panel and the dark floor of its cutout are fixed; the receptacle and the plug's tip are
    collision geoms of group 3, hidden from the camera (a port in the shadow of its bezel, a tip
    that a 64 px view at ~6.5 mm a pixel would not resolve anyway: the grasp angle moves it by
    at most 8 mm, the offset the slot by 5 mm); the housing sits between the fingers, which hide it.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    shear fields, 22-d ``proprio``). The gripper starts closed; opening it drops the plug.

    ## Randomisation (``ranges``; uniform, drawn in this order; ``config.extra[name] = (low, high)``)
    | name | range | unit | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | ``grasp_angle`` | ±10° (±0.1745) | rad | **no** (tip hidden) | touch, from step 0: the housing's imprint is a band 8 mm wide along each pad, turned on the pad by the grasp angle (its edges run towards higher columns nearer the palm for a positive angle; both pads alike); the sensor's 0.8 mm ray grid reads it to within about 3° (``read_band``) |
    | ``socket_dx``, ``socket_dy`` | ±5 mm (±0.005) each | m | **no** (receptacle hidden; the cutout is fixed) | contact: a tip off the slot is held up by the receptacle's face, so the plug slides into the hand and the imprint's lower end moves towards the palm; a tip within the 1 mm clearance plus the 2 mm chamfer of the axis can go in |
    | ``start_x``, ``start_y`` | ±2 cm each | m | yes | proprio: hand start relative to the nominal slot axis |
    | ``tip_height`` | 45-60 mm | m | yes | proprio: the tip's height above the top face at the start (tool centre point 91-106 mm above it) |

    ``hidden_variables = ("grasp_angle", "socket_dx", "socket_dy")``. The hand starts pointing
    straight down (identity orientation, fingers closing along world y), at a pose that depends
    only on the visible draws; the gripper closed on the housing (servos commanded fully closed,
    about 9 N per pad); the plug settles in the grasp during ``settle_steps`` = 100 physics steps
    (0.2 s) and is held with the imprint present at step 0.

    ## Success
    The plug's tip (the centre of its leading face) is more than 15 mm below the receptacle's top
    face, within 5 mm horizontally of the slot's axis, and the plug's axis is within 15° of vertical
    (inside the slot, 1 mm clearance allows a few degrees).

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.3 * align + 0.2 * align * upright + 0.2 * align * near + 0.3 * align * depth_frac`` with
    ``align = exp(-e / 0.01)``, e the horizontal distance (m) of the tip from the slot's axis,
    ``upright = max(0, 1 - tilt / 30°)``, ``near = exp(-h / 0.03)``, h the tip's height above the
    top face (clipped at 0), ``depth_frac`` the depth below the top face over 15 mm, clipped to
    [0, 1]. A success step gives 1.0.

    ## Expert and blind ceiling (seeds 0-99, noise 0.1; ``python -m recipes.blind_ceiling`` at ``ab7216d``)
    Full expert (``envs.experts.insert_hdmi``: the angle from the imprint, the slot found by probing
    and feeling the plug slide into the hand): 95 % (98 % over seeds 100-399; at ``6590f6d``, before
    the rays' far hits were dropped, 965 of seeds 0-999).
    Touch-blind (upright by the prior 0°, push at the nominal slot axis): 32 %; fed ``blank_touch``,
    the full expert acts exactly as the blind one (32 %). The blind successes span the whole angle
    range (the chamfer and walls turn the plug upright in the grasp): what the blind cannot do is find an offset slot, since without touch a
    blocked tip and an inserted one feel alike (the plug slides, the arm is not held up) and a
    blocked full-depth push slides the plug about its grip length into the hand.

    ## Version history
    v0: initial release.
    v1: randomisation as data (``ranges``, ``hidden_variables``: grasp angle and socket offset);
    the receptacle behind a fixed panel cutout and the tip hidden from the camera, so that ``rgb`` at
    reset does not depend on the hidden variables; housing 8 mm wide (was 16, wider than the
    14.3 mm GelSight Mini pad) and 20 mm thick, its lower end on the pad, so that the band's edges
    and end show (slot, chamfer, tolerances and ranges unchanged); the expert feels instead of
    reading the true slot. Blind ceiling 32 %, full expert 95 % (seeds 0-99, at ``ab7216d``).
    """

    xml_file = "insert_hdmi.xml"
    ranges = {
        "grasp_angle": (-GRASP_ANGLE_MAX, GRASP_ANGLE_MAX),
        "socket_dx": (-SOCKET_OFFSET_MAX, SOCKET_OFFSET_MAX),
        "socket_dy": (-SOCKET_OFFSET_MAX, SOCKET_OFFSET_MAX),
        "start_x": (-0.02, 0.02),
        "start_y": (-0.02, 0.02),
        "tip_height": (0.045, 0.06),
    }
    hidden_variables = ("grasp_angle", "socket_dx", "socket_dy")
    workspace_low = np.array([-0.15, -0.13, 0.02])
    workspace_high = np.array([0.15, 0.17, 0.25])
    settle_steps = 100

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        self._plug = self._id(mujoco.mjtObj.mjOBJ_BODY, "plug")
        self._plug_qpos = self.model.jnt_qposadr[self.model.body_jntadr[self._plug]]
        self._plug_qvel = self.model.jnt_dofadr[self.model.body_jntadr[self._plug]]
        self._socket = self._id(mujoco.mjtObj.mjOBJ_BODY, "socket")
        self._socket_geoms = {
            i for i in range(self.model.ngeom)
            if self.model.body_weldid[self.model.geom_bodyid[i]] == 0 and self.model.geom_contype[i]
            and i != self._id(mujoco.mjtObj.mjOBJ_GEOM, "table")
        }
        self._plug_geoms = {i for i in range(self.model.ngeom) if self.model.geom_bodyid[i] == self._plug}

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s = self.sample
        self.model.body_pos[self._socket] = [SOCKET_NOMINAL[0] + s["socket_dx"], SOCKET_NOMINAL[1] + s["socket_dy"], 0.0]
        hand_quat = np.array([1.0, 0.0, 0.0, 0.0])
        in_hand = rotvec_to_quat(np.array([0.0, s["grasp_angle"], 0.0]))
        # The hand's pose does not depend on the hidden variables (else proprio would tell them).
        start = SOCKET_NOMINAL + [s["start_x"], s["start_y"]]
        hand = np.array([*start, SOCKET_TOP + s["tip_height"] - TIP_LOCAL[2]])
        self.set_hand_pose(hand, hand_quat, 2 * HOUSING_HALF_Y - 0.001)
        self.data.ctrl[self._finger_act] = MIN_HALF_GAP  # commanded closed
        q = self._plug_qpos
        self.data.qpos[q : q + 3] = hand
        self.data.qpos[q + 3 : q + 7] = quat_mul(hand_quat, in_hand)
        self.data.qvel[self._plug_qvel : self._plug_qvel + 6] = 0.0

    def _metrics(self):
        """(tip position, plug axis (unit, from the tip towards the housing), depth below the top
        face, horizontal distance of the tip from the slot's axis, tilt from vertical in rad)."""
        q = self._plug_qpos
        rot = quat_to_mat(self.data.qpos[q + 3 : q + 7])
        tip = self.data.qpos[q : q + 3] + rot @ TIP_LOCAL
        axis = rot[:, 2]
        slot = self.model.body_pos[self._socket]
        depth = SOCKET_TOP - tip[2]
        xy = tip[:2] - slot[:2]
        xy_err = math.sqrt(xy.dot(xy))  # np.linalg.norm's value, without its overhead
        tilt = float(np.arccos(min(max(float(axis[2]), -1.0), 1.0)))  # (np.clip's value)
        return tip, axis, depth, xy_err, tilt

    def _is_success(self) -> bool:
        _, _, depth, xy_err, tilt = self._metrics()
        return bool(depth > DEPTH_SUCCESS and xy_err < XY_SUCCESS and tilt < TILT_SUCCESS)

    def _dense_reward(self) -> float:
        _, _, depth, xy_err, tilt = self._metrics()
        align = np.exp(-xy_err / 0.01)
        upright = max(0.0, 1.0 - tilt / (30.0 * DEG))
        near = np.exp(-max(-depth, 0.0) / 0.03)
        depth_frac = float(np.clip(depth / DEPTH_SUCCESS, 0.0, 1.0))
        return float(0.3 * align + 0.2 * align * upright + 0.2 * align * near + 0.3 * align * depth_frac)

    def _contacts(self) -> tuple[bool, int]:
        """(whether the plug touches the socket, how many pads touch the plug)."""
        socket = not self.contact_partners(self._plug_geoms).isdisjoint(self._socket_geoms)
        return socket, sum(self.pads_touching(self._plug_geoms))

    def true_state(self) -> dict:
        """The simulator's truth, for tests and diagnostics only (never for an expert): the tip,
        the slot's axis at the top face, depth, horizontal error and tilt."""
        tip, axis, depth, xy_err, tilt = self._metrics()
        touching, n_pads = self._contacts()
        slot = self.model.body_pos[self._socket]
        return {
            "plug_tip": tip, "plug_axis": axis, "slot_top": np.array([slot[0], slot[1], SOCKET_TOP]),
            "depth": float(depth), "xy_error": xy_err, "tilt": tilt,
            "socket_contact": bool(touching), "pads_touching": int(n_pads),
        }

    def privileged_state(self) -> dict:
        """What the camera sees, all the expert may read from the simulator: the panel's cutout (at
        the nominal slot axis) and the top face's height. The receptacle inside the cutout and the
        plug's tip are hidden from the camera (group 3), and the housing is occluded by the fingers."""
        return {"slot_nominal": np.array([*SOCKET_NOMINAL, SOCKET_TOP])}
