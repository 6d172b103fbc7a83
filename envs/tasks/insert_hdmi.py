"""InsertHDMI: align a connector held at an unknown in-hand angle and insert it into a socket (after UniVTAC)."""

from __future__ import annotations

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
#: The plug's tip (its leading face's centre) in the plug frame, m.
TIP_LOCAL = np.array([0.0, 0.0, -0.046])
#: Half thickness of the cable housing between the pads (plug y), m.
HOUSING_HALF_Y = 0.008
#: Insertion depth of the tip below the socket's top face for success, m.
DEPTH_SUCCESS = 0.015
#: Largest horizontal distance of the tip from the slot's axis for success, m.
XY_SUCCESS = 0.005
#: Largest tilt of the plug's axis from vertical for success, rad.
TILT_SUCCESS = 15.0 * DEG


class InsertHDMIEnv(VisuoTactileEnv):
    """Insert a flat connector, held at an unknown in-hand angle, into a slot placed with a small unknown offset.

    ## Description
    A plug (an HDMI-like connector, 12 g) is already held between the gel pads at the start: its
    cable housing (16 mm wide along the hand's x, 16 mm thick between the pads, 32 mm long) is
    pinched by the closed gripper, and its flat tip (20 x 8 mm cross-section, 30 mm long) sticks
    out 35 mm below the pads' lower edge. The plug is turned in the hand about the pads' normal
    (the hand's y axis) by an unknown grasp angle, so its insertion axis is tilted in the hand's
    x-z plane. A socket block (25 mm tall, walls 8 mm thick) stands on the table with a vertical
    22 x 10 mm slot, 25 mm deep (1 mm clearance per side, a 2 mm x 45° chamfer at the mouth; the
    slot's long side along world x). The plug must be turned upright, brought over the slot and
    pushed in at least 15 mm. Contacts are MuJoCo's: a tilted or offset plug stops on the socket's
    top face or chamfer, or jams between the walls.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    15-d ``proprio``). Nothing task-specific. The gripper starts closed; opening it drops the plug.

    ## Starting state (uniform distributions)
    | variable | range | seen by the camera? | revealed by |
    |---|---|---|---|
    | grasp angle: the plug's rotation in the hand about the hand's y axis (the pads' normal), about the tool centre point | ±10° | **hardly**: the fingers hide the housing; only the 35 mm of tip below them tilts, its end moving by at most ±8 mm (about ±1 px at 64 px; ≤ 10 of 4096 pixels change visibly between 0° and ±9°) | touch, from step 0: the housing's imprint is a 16 mm wide band running along each pad (rows), and the band is turned on the pad by exactly the grasp angle: its column centroid moves by tan(angle) pixels per row, the same way on both pads (positive angle: towards higher columns nearer the palm) |
    | socket offset from the nominal (0, 0.02) m, x and y each | ±5 mm | **hardly**: at 64 px a pixel spans about 6.5 mm on the socket | contact: a tip that lands off the slot stops on the top face or slides down the chamfer (the hand's descent stops); the off-axis load shifts the imprint: an offset along x moves the band along the pads' columns (about 0.5 px for 4 mm, both pads alike), one along y loads one pad more than the other (summed indentation 3-5% apart, row centroids moving in opposite directions) |
    | hand start, relative to the socket's nominal slot axis | x, y ∈ ±2 cm; the tool centre point 91-106 mm above the top face (so the tip 44-60 mm above it) | yes | proprio |

    The hand starts pointing straight down (identity orientation: fingers closing along world y),
    the gripper closed on the housing (the servos commanded fully closed, about 8 N per pad); the
    plug settles in the grasp during ``settle_steps`` = 100 physics steps (0.2 s) before the first
    observation, and is held firmly with the imprint present at step 0.

    ``config.extra`` keys override the ranges: ``grasp_angle_deg`` (max |grasp angle|, degrees,
    default 10) and ``socket_offset`` (max |offset| per axis, m, default 0.005).

    ## Success
    The plug's tip (the centre of its leading face) is more than 15 mm below the socket's top face,
    within 5 mm horizontally of the slot's axis, and the plug's axis is within 15° of vertical
    (a plug inside the slot with 1 mm clearance has less than 3° of play).

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.3 * align + 0.2 * align * upright + 0.2 * align * near + 0.3 * align * depth_frac`` with
    ``align = exp(-e / 0.01)``, e the horizontal distance (m) of the tip from the slot's axis,
    ``upright = max(0, 1 - tilt / 30°)``, ``near = exp(-h / 0.03)``, h the tip's height above the
    top face (clipped at 0), ``depth_frac`` the depth below the top face over 15 mm, clipped to
    [0, 1]. A success step gives 1.0.

    ## Version history
    v0: initial release.
    """

    xml_file = "insert_hdmi.xml"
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
            if self.model.geom_bodyid[i] == self._socket and self.model.geom_contype[i]
        }
        self._plug_geoms = {i for i in range(self.model.ngeom) if self.model.geom_bodyid[i] == self._plug}
        extra = self.config.extra
        self._angle_range = float(extra.get("grasp_angle_deg", 10.0)) * DEG
        self._offset_range = float(extra.get("socket_offset", 0.005))
        self.grasp_angle = 0.0
        self.socket_offset = np.zeros(2)

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        rng = self.np_random
        # Draw every variable in a fixed order, so that overriding one range leaves the others alone.
        self.grasp_angle = float(rng.uniform(-self._angle_range, self._angle_range))
        self.socket_offset = rng.uniform(-self._offset_range, self._offset_range, 2)
        start_xy = rng.uniform(-0.02, 0.02, 2)
        tip_height = rng.uniform(0.045, 0.06)

        self.model.body_pos[self._socket] = [*(SOCKET_NOMINAL + self.socket_offset), 0.0]
        hand_quat = np.array([1.0, 0.0, 0.0, 0.0])
        in_hand = rotvec_to_quat(np.array([0.0, self.grasp_angle, 0.0]))
        # The hand's height does not depend on the grasp angle (else proprio would tell it).
        hand = np.array([*(SOCKET_NOMINAL + start_xy), SOCKET_TOP + tip_height - TIP_LOCAL[2]])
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
        xy_err = float(np.linalg.norm(tip[:2] - slot[:2]))
        tilt = float(np.arccos(np.clip(axis[2], -1.0, 1.0)))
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

    def privileged_state(self) -> dict:
        tip, axis, depth, xy_err, tilt = self._metrics()
        q = self._plug_qpos
        hand_rot = quat_to_mat(self.hand_quat)
        plug_rot = quat_to_mat(self.data.qpos[q + 3 : q + 7])
        touching, n_pads = self._contacts()
        return {
            "plug_pos": self.data.qpos[q : q + 3].copy(),
            "plug_quat": self.data.qpos[q + 3 : q + 7].copy(),
            "plug_tip": tip,
            "plug_axis": axis,
            # The plug's pose in the hand frame now (it may have turned or slipped since reset).
            "tip_in_hand": hand_rot.T @ (tip - self.hand_pos),
            "plug_rot_in_hand": hand_rot.T @ plug_rot,
            "grasp_angle": float(self.grasp_angle),
            "socket_offset": self.socket_offset.copy(),
            "slot_top": np.array([*self.model.body_pos[self._socket][:2], SOCKET_TOP]),
            "depth": float(depth),
            "xy_error": xy_err,
            "tilt": tilt,
            "socket_contact": bool(touching),
            "pads_touching": int(n_pads),
        }
