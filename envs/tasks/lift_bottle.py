"""LiftBottle: grasp a bottle lying against a wall, lift it level and hold it, its base near the wall."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import quat_to_mat, rotvec_to_quat

WALL_X = 0.10  # m, the wall's face
HALF_LENGTH = 0.085  # m, centre to base (the +x end of the capsule body)
STRAIGHT_HALF = 0.06  # m, half-length of the body's straight (cylindrical) part
RADIUS = 0.025  # m, the bottle body's radius
LIFT = 0.05  # m, rise of the bottle's centre for success
LEVEL_DEG = 5.0  # largest tilt of the axis from horizontal that counts as level
WALL_REACH = 0.05  # m, largest distance of the base's centre from the wall's face
HOLD_STEPS = 20  # control steps (1 s) the bottle must stay lifted and level
REWARD_REACH_SCALE = 0.05  # m, length scale of the dense reward's reach term
REWARD_LEVEL_DEG = 30.0  # tilt at which the dense reward's level factor reaches 0


class LiftBottleEnv(VisuoTactileEnv):
    """Grasp a horizontal bottle whose centre of mass is hidden, lift it level and hold it near a wall.

    ## Description
    A bottle (a capsule: radius 2.5 cm, straight body 12 cm, ends 8.5 cm from its centre, with a
    neck and a cap at the -x end) lies on the table along x, its base (+x end) towards a wall whose
    face is at x = 0.10 m. Inside it, a ballast puts the centre of mass somewhere along the
    straight part of the axis; the outside looks the same wherever it is. The gripper starts open
    above the table. The bottle must be grasped from above (fingers closing across it), lifted
    level and held so for 1 s, its base kept within 5 cm of the wall. The soft gel pads cannot
    hold the gravity torque of an off-centre grasp: pinched at a lever arm ``s`` from the centre of
    mass, the bottle turns in the grasp at a rate that grows with ``mass * s`` (measured: about
    3.3°/s per kg·cm), so only a grasp close to the centre of mass stays level for the hold.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    shear fields, 22-d ``proprio``).

    ## Starting state (uniform distributions; ``ranges`` key in brackets)
    | variable | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | bottle yaw (``yaw``) | ±0.1745 (±10°) | rad | yes | camera |
    | base gap to the wall (``wall_gap``) | 0-0.02 | m | yes | camera |
    | bottle y (``y``) | ±0.06 | m | yes | camera |
    | centre-of-mass offset along the axis from the body's centre, + towards the base (``com_offset``) | ±0.05 (within the straight part, so that the bottle lies flat) | m | **no** | touch (below) |
    | mass (``mass``, sand ballast) | 0.6-1.4 | kg | **no** | touch (below) |
    | hand start x (``hand_x``) | -0.08-0 | m | yes | proprio |
    | hand start y (``hand_y``) | ±0.05 | m | yes | proprio |
    | hand start z (``hand_z``) | 0.14-0.18 | m | yes | proprio |

    The hand starts pointing down, open (gap 8 cm), yaw 0. ``config.extra[key] = (low, high)``
    overrides the range of any key of the table, in its units.

    The bottle is placed resting on the table (no settling before the first observation, so that
    the camera's first image cannot depend on the ballast). The bottle-table contact has sliding
    friction 0.5 and rolling resistance (1 mm), so a released bottle stops within a few mm instead
    of rolling on.

    What touch shows: the grasp imprints a band across each pad (along the image columns, the
    bottle's axis). Lifted off its centre of mass, the bottle turns in the grasp about the fingers'
    closing axis, so the band rotates in the indentation maps and the shear fields turn:
    counter-clockwise in (column, row) when the grasp is on the base's side of the centre of mass
    (the band's row, and the displacement towards the palm, grow with the column), clockwise on the
    neck's side, at a rate that grows with ``mass * lever arm``; and the bottle's weight slides it
    towards the fingertips (the band's row falls, the shear field points to the tip) at a rate that
    grows with ``mass`` alone. Their ratio (torque over weight) is the lever arm: touch says where
    the centre of mass is, the camera cannot.

    ## Success
    The bottle has been lifted and level for the last ``HOLD_STEPS`` (20) control steps: on each of
    them its axis is within 5° of horizontal, its centre at least 5 cm above its resting height
    (z ≥ 0.075 m) and the centre of its base within 5 cm of the wall's face.

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.05) + 0.2 * [both pads touch the bottle] + 0.5 * lift_frac * level * [wall]
    + 0.1 * hold / 20`` (1.0 on success), with d the distance from the tool centre point to the
    bottle's centre of mass, ``lift_frac`` the bottle's rise over 5 cm clipped to [0, 1],
    ``level = max(0, 1 - tilt / 30°)``, ``[wall]`` = 1 while the base is within 5 cm of the wall,
    and ``hold`` the number of consecutive steps (up to now) that met the success condition.

    ## Privileged state
    ``privileged_state()``: ``bottle_centre`` (m, world; the centre of the body, not the centre of
    mass) and ``bottle_axis`` (unit, towards the base) are what the camera sees; the expert reads
    them only at reset, before the hidden centre of mass has moved anything. ``tilt_deg``,
    ``rise``, ``wall_distance`` and ``hold_steps`` are for tests, rewards and diagnostics: once the
    bottle is lifted they are caused by the hidden centre of mass, and no expert may read them.
    The hidden variables themselves are in ``env.hidden`` / ``info["hidden"]`` only.

    ## Measured (seeds 0-99, default config, expert noise 0.1; ``python -m recipes.blind_ceiling`` at ``89f4370``)
    Touch-blind expert (``make_expert(env, touch=False)``: grasp the visible centre, lift at once
    and hold): 21 %, the blind ceiling (it succeeds only when ``mass * |com_offset|`` is below
    about 1.1 kg·cm). Full expert: 100 %. The full expert fed ``envs.blank_touch``: 21 %, the same episodes as the
    touch-blind one.

    ## Version history
    v0: initial release.
    v1: the centre of mass ranges over ±5 cm (±3.5 cm in v0) of a longer bottle (straight part
    12 cm, 9 cm in v0); success needs the lifted, level bottle held for 1 s (v0: the first level
    lifted step), so the in-hand creep of an off-centre grasp fails it; the hand start is in
    ``ranges``; ``privileged_state()`` no longer holds the centre of mass.
    """

    xml_file = "lift_bottle.xml"
    ranges = {
        "yaw": (-np.radians(10), np.radians(10)),
        "wall_gap": (0.0, 0.02),
        "y": (-0.06, 0.06),
        "com_offset": (-0.05, 0.05),
        "mass": (0.6, 1.4),
        "hand_x": (-0.08, 0.0),
        "hand_y": (-0.05, 0.05),
        "hand_z": (0.14, 0.18),
    }
    hidden_variables = ("com_offset", "mass")
    #: No settling at reset: the bottle is placed resting on the table (touching it, at rest) and the
    #: first observation shows it exactly so. Settling would let the hidden centre of mass tip it
    #: by about 0.03° (the soft table contact sinks more under the heavy end), enough to change a few
    #: camera pixels: the camera must not see the ballast.
    settle_steps = 0
    workspace_low = np.array([-0.2, -0.2, 0.0])
    workspace_high = np.array([0.09, 0.2, 0.3])

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        lo, hi = self.ranges["com_offset"]
        if max(abs(lo), abs(hi)) > STRAIGHT_HALF:
            raise ValueError(
                f"config.extra['com_offset'] must lie within the bottle's straight part, "
                f"[-{STRAIGHT_HALF}, {STRAIGHT_HALF}] m, so that it lies flat; got {(lo, hi)}"
            )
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
        self._hold = 0
        self._hold_time = -1.0

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s = self.sample
        yaw, gap, y, mass = s["yaw"], s["wall_gap"], s["y"], s["mass"]
        axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        # Base centre on the wall side; with yaw the base's corner must clear the wall too.
        base = np.array([WALL_X - gap - RADIUS * abs(np.sin(yaw)), y, RADIUS])
        centre = base - axis * HALF_LENGTH
        q = self._bottle_qpos
        self.data.qpos[q : q + 3] = centre
        self.data.qpos[q + 3 : q + 7] = rotvec_to_quat(np.array([0.0, 0.0, yaw]))
        self.model.body_ipos[self._bottle] = [s["com_offset"], 0.0, 0.0]
        self.model.body_mass[self._bottle] = mass
        # A solid cylinder's inertia about its centre of mass (axis along body x).
        ixx = 0.5 * mass * RADIUS**2
        iyy = mass * (3 * RADIUS**2 + (2 * HALF_LENGTH) ** 2) / 12.0
        self.model.body_inertia[self._bottle] = [ixx, iyy, iyy]
        # Constraint softness is scaled by inverse weights computed from the masses at compile
        # time; recompute them for this episode's mass (else a heavy bottle's contacts diverge).
        mujoco.mj_setConst(self.model, self.data)
        self.set_hand_pose([s["hand_x"], s["hand_y"], s["hand_z"]], [1.0, 0.0, 0.0, 0.0], 0.08)
        self._hold = 0
        self._hold_time = -1.0

    def _bottle_pose(self):
        q = self._bottle_qpos
        centre = self.data.qpos[q : q + 3].copy()
        axis = quat_to_mat(self.data.qpos[q + 3 : q + 7])[:, 0]  # body x, towards the base
        return centre, axis

    def _metrics(self):
        """(tilt of the axis from horizontal, deg; rise of the centre, m; base's distance from the wall, m)."""
        centre, axis = self._bottle_pose()
        tilt = np.degrees(np.arcsin(min(abs(float(axis[2])), 1.0)))  # (np.clip's value)
        base = centre + axis * HALF_LENGTH
        rise = centre[2] - RADIUS
        return tilt, rise, WALL_X - base[0]

    def lifted_level(self) -> bool:
        """The success condition of one step: lifted 5 cm, level within 5°, base near the wall."""
        tilt, rise, wall_dist = self._metrics()
        return bool(tilt < LEVEL_DEG and rise >= LIFT and wall_dist < WALL_REACH)

    def _update_hold(self) -> int:
        """Consecutive control steps, up to the current state, that were ``lifted_level()``.

        Counted once per simulated instant (``data.time``), so calling it again on the same state
        (``_is_success`` then ``_dense_reward``) does not count twice."""
        if self.data.time != self._hold_time:
            self._hold = self._hold + 1 if self.lifted_level() else 0
            self._hold_time = float(self.data.time)
        return self._hold

    def _is_success(self) -> bool:
        return self._update_hold() >= HOLD_STEPS

    def _dense_reward(self) -> float:
        tilt, rise, wall_dist = self._metrics()
        com = self.data.xipos[self._bottle]
        reach = np.exp(-np.linalg.norm(self.hand_pos - com) / REWARD_REACH_SCALE)
        touching = all(self.pads_touching(self._bottle_geoms))
        level = max(0.0, 1.0 - tilt / REWARD_LEVEL_DEG)
        lift = np.clip(rise / LIFT, 0.0, 1.0) * level * (wall_dist < WALL_REACH)
        hold = min(self._update_hold(), HOLD_STEPS) / HOLD_STEPS
        return float(0.2 * reach + 0.2 * touching + 0.5 * lift + 0.1 * hold)

    def privileged_state(self) -> dict:
        """See the class docstring: only ``bottle_centre`` and ``bottle_axis`` at reset are for experts."""
        centre, axis = self._bottle_pose()
        tilt, rise, wall_dist = self._metrics()
        return {
            "bottle_centre": centre,
            "bottle_axis": axis,
            "tilt_deg": float(tilt),
            "rise": float(rise),
            "wall_distance": float(wall_dist),
            "hold_steps": int(self._hold),
        }
