"""LiftBottle: grasp a bottle lying against a wall and lift it level, its base kept near the wall."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import quat_to_mat, rotvec_to_quat

WALL_X = 0.10  # m, the wall's face
HALF_LENGTH = 0.07  # m, centre to base (the +x end of the capsule body)
LIFT = 0.05  # m, rise of the bottle's centre for success
RADIUS = 0.025  # m, the bottle body's radius
LEVEL_DEG = 5.0  # largest tilt of the axis from horizontal that counts as level


class LiftBottleEnv(VisuoTactileEnv):
    """Grasp a horizontal bottle whose centre of mass is hidden, and lift it level near a wall.

    ## Description
    A bottle (a capsule: radius 2.5 cm, body 14 cm long, with a neck) lies on the table along x,
    its base (+x end) towards a wall whose face is at x = 0.10 m. Inside it, a ballast puts the
    centre of mass somewhere along the axis. The gripper starts open above the table. The bottle
    must be grasped from above (fingers closing across it) and lifted level, its base kept within
    5 cm of the wall. Pinched far from the centre of mass, the bottle turns in the grasp under
    gravity and tips: the grasp has to sit close to the centre of mass.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    15-d ``proprio``).

    ## Starting state (uniform distributions)
    | variable | range | seen by the camera? | revealed by |
    |---|---|---|---|
    | bottle yaw | ±10° | yes | camera |
    | base gap to the wall | 0-2 cm | yes | camera |
    | bottle y | ±6 cm | yes | camera |
    | centre-of-mass offset along the axis, from the body's centre | ±3.5 cm (within the straight part, so that it lies flat) | **no** | touch: lifted off-centre, the bottle pivots in the grasp, so the imprint (a band across the pads) rotates and the heavy end drops; the direction of the rotation tells the side of the ballast |
    | mass (sand ballast) | 0.6-1.4 kg | **no** | touch: the imprint's rotation under load grows with mass × offset |
    | hand start | x ∈ [-0.08, 0], y ∈ [-0.05, 0.05], z ∈ [0.14, 0.18] m, pointing down, open | yes | proprio |

    ``config.extra`` keys override the ranges: ``com_offset`` (max |offset|, m), ``mass`` ((low, high), kg).

    ## Success
    The bottle's axis is within 5° of horizontal, its centre at least 5 cm above its resting height
    (z ≥ 0.075 m) and the centre of its base within 5 cm of the wall's face.

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.05) + 0.2 * [both pads touch the bottle] + 0.6 * lift_frac * level``, with d
    the distance from the tool centre point to the bottle's centre of mass, ``lift_frac`` the
    bottle's rise over 5 cm clipped to [0, 1], ``level`` = max(0, 1 - tilt / 30°), and 0 for the
    last term while the base is more than 5 cm from the wall.

    ## Version history
    v0: initial release.
    """

    xml_file = "lift_bottle.xml"
    ranges = {
        "yaw": (-np.radians(10), np.radians(10)),
        "wall_gap": (0.0, 0.02),
        "y": (-0.06, 0.06),
        "com_offset": (-0.035, 0.035),
        "mass": (0.6, 1.4),
    }
    hidden_variables = ("com_offset", "mass")
    workspace_low = np.array([-0.2, -0.2, 0.0])
    workspace_high = np.array([0.09, 0.2, 0.3])

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        self._bottle = self._id(mujoco.mjtObj.mjOBJ_BODY, "bottle")
        joint = self.model.body_jntadr[self._bottle]
        self._bottle_qpos = self.model.jnt_qposadr[joint]
        # The ballast moves the inertial frame at reset: tell MuJoCo not to assume that it
        # coincides with the body frame (the compiler found it did for the nominal model).
        self.model.body_sameframe[self._bottle] = 0
        self.model.body_simple[self._bottle] = 0
        self._bottle_geoms = {
            i for i in range(self.model.ngeom) if self.model.geom_bodyid[i] == self._bottle
        }

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        rng = self.np_random
        s = self.sample
        yaw, gap, y, mass = s["yaw"], s["wall_gap"], s["y"], s["mass"]
        self.com_offset = s["com_offset"]
        axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        # Base centre on the wall side; with yaw the base's corner must clear the wall too.
        base = np.array([WALL_X - gap - RADIUS * abs(np.sin(yaw)), y, RADIUS])
        centre = base - axis * HALF_LENGTH
        q = self._bottle_qpos
        self.data.qpos[q : q + 3] = centre
        self.data.qpos[q + 3 : q + 7] = rotvec_to_quat(np.array([0.0, 0.0, yaw]))
        self.model.body_ipos[self._bottle] = [self.com_offset, 0.0, 0.0]
        self.model.body_mass[self._bottle] = mass
        # A solid cylinder's inertia about its centre of mass (axis along body x).
        ixx = 0.5 * mass * RADIUS**2
        iyy = mass * (3 * RADIUS**2 + (2 * HALF_LENGTH) ** 2) / 12.0
        self.model.body_inertia[self._bottle] = [ixx, iyy, iyy]
        # Constraint softness is scaled by inverse weights computed from the masses at compile
        # time; recompute them for this episode's mass (else a heavy bottle's contacts diverge).
        mujoco.mj_setConst(self.model, self.data)
        hand = np.array([rng.uniform(-0.08, 0.0), rng.uniform(-0.05, 0.05), rng.uniform(0.14, 0.18)])
        self.set_hand_pose(hand, [1.0, 0.0, 0.0, 0.0], 0.08)

    def _bottle_pose(self):
        q = self._bottle_qpos
        centre = self.data.qpos[q : q + 3].copy()
        axis = quat_to_mat(self.data.qpos[q + 3 : q + 7])[:, 0]  # body x, towards the base
        return centre, axis

    def _metrics(self):
        centre, axis = self._bottle_pose()
        tilt = np.degrees(np.arcsin(np.clip(abs(axis[2]), 0.0, 1.0)))
        base = centre + axis * HALF_LENGTH
        rise = centre[2] - RADIUS
        return tilt, rise, WALL_X - base[0]

    def _is_success(self) -> bool:
        tilt, rise, wall_dist = self._metrics()
        return bool(tilt < LEVEL_DEG and rise >= LIFT and wall_dist < 0.05)

    def _dense_reward(self) -> float:
        tilt, rise, wall_dist = self._metrics()
        com = self.data.xipos[self._bottle]
        reach = np.exp(-np.linalg.norm(self.hand_pos - com) / 0.05)
        lift = np.clip(rise / LIFT, 0.0, 1.0) * max(0.0, 1.0 - tilt / 30.0) * (wall_dist < 0.05)
        return float(0.2 * reach + 0.2 * all(self.pads_touching(self._bottle_geoms)) + 0.6 * lift)

    def privileged_state(self) -> dict:
        centre, axis = self._bottle_pose()
        tilt, rise, wall_dist = self._metrics()
        return {
            "bottle_centre": centre,
            "bottle_axis": axis,
            "com_offset": float(self.com_offset),
            "com": self.data.xipos[self._bottle].copy(),
            "tilt_deg": float(tilt),
            "rise": float(rise),
            "wall_distance": float(wall_dist),
        }
