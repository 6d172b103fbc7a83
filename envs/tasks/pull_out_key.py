"""Pull-out key: turn a key in its lock until it stops, then withdraw it (after UniVTAC)."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv

DEG = np.pi / 180.0

#: Height of the bow's centre above the key's frame (the housing's top face) at key_lift = 0, m.
BOW_HEIGHT = 0.021
#: Height of the housing's top face above the table, m.
HOUSING_TOP = 0.045
#: key_lift (m) at which the key counts as withdrawn: its blade's tip is 5 mm above the housing.
WITHDRAWN = 0.045


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion of a rotation by ``yaw`` rad about world z."""
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])


class PullOutKeyEnv(VisuoTactileEnv):
    """Turn a key in its lock until it meets a stop that only touch reveals, then pull it out.

    ## Description
    A lock housing (5 x 5 x 4.5 cm, opaque) stands on the table with a key in its keyway. The
    key's bow, a flat brass plate 26 mm wide, 26 mm tall and 6 mm thick, stands 8 mm above the
    housing's top face (its centre 21 mm above it). The key turns about the vertical axis
    (counter-clockwise seen from above, positive about world z) from a small start angle until a
    stop, a joint limit at the angle ``stop`` from the keyway; it can only be withdrawn there: a pin
    on the hidden blade sits under a ward inside the housing, and the ward's notch is at the stop
    angle (it blocks lifting while the key is more than about 3° short of the stop; the pin leaves
    the ward once the key is 9 mm up, after which the key could turn back freely). The gripper
    must pinch the bow between its pads from above (fingers closing across the bow's faces), turn
    the hand about the vertical until the key stops turning, and pull the key up 4.5 cm.

    Grip: fully closed on the bow the finger servos squeeze it with about 2-3 N per pad (gels
    pressed about 1 mm), so the pads' friction (1.2) holds up to about 5 N along the bow against
    the key's 0.2 N weight (20 g) and the slide's damping (0.5 N s/m). Turning needs no friction: a
    plate held between two parallel pads turns with them (the bow lags the hand by under 1° while
    it turns freely). Pulling while the ward still blocks makes the pads slip off the bow. Each
    finger closes only to the hand's centre line, so the hand must stay centred on the bow
    (within about 2.5 mm across it) or one pad loses contact.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    15-d ``proprio``); nothing task-specific.

    ## Starting state (uniform distributions)
    | variable | range | seen by the camera? | revealed by |
    |---|---|---|---|
    | housing centre (x, y) | ±3 cm each | yes | camera |
    | keyway yaw ``slot_yaw`` | ±45° | yes (housing, keyway mark) | camera |
    | key start angle ``start``, from the keyway | 0-10° (fully inserted) | yes (the bow) | camera |
    | stop angle ``stop``, from the keyway | 45-90° (hinge range [-5°, stop]; the ward's notch turns with it) | **no**: ward and pin are hidden geoms (group 3) inside the opaque housing | touch and motion history: at the stop the key stops turning while the hand turns on, and the bow twists between the pads: the even imprint over each whole pad becomes a deeper one at one side edge of each pad (opposite edges on the two pads, the bow lying diagonally between them) |
    | hand start | 9-12 cm above the bow's centre, within ±3 cm of it horizontally, yawed ±20°, open (9 cm), pointing down | yes | proprio |

    ``config.extra`` keys override the ranges: ``stop_deg`` ((low, high), default (45, 90)),
    ``slot_yaw_deg`` (half-range, default 45), ``start_deg`` ((low, high), default (0, 10)) and
    ``housing_xy`` (half-range, m, default 0.03). The draws are made in a fixed order, so changing
    one range leaves the others' values as they were for the same seed.

    The scripted expert (``envs.experts.pull_out_key``) never reads the stop angle: it turns at a
    constant rate and stops turning only after the bow has stayed twisted between the pads for 2
    steps, presses on against the stop for 3 more steps so that the twisted imprint is in the
    observation history, then pulls straight up (re-grasping and turning on if the key does not
    come up). Its behaviour depends on the stop only after touch has revealed it.

    ## Success
    ``key_lift >= 0.045`` m (the blade's tip is clear of the housing, the slide's end is at
    0.06 m) with the bow touching both pads.

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.03) + 0.2 * grasp + 0.3 * turn + 0.3 * grasp * lift``, with d the distance
    from the tool centre point to the bow's centre, ``grasp`` 1 while the bow touches both pads,
    ``turn = clip((key angle - start) / (stop - start), 0, 1)`` and
    ``lift = clip(key_lift / 0.045, 0, 1)``.

    ## Version history
    v0: initial release.
    """

    xml_file = "pull_out_key.xml"
    workspace_low = np.array([-0.25, -0.25, 0.02])
    workspace_high = np.array([0.25, 0.25, 0.35])

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        m = self.model
        self._lock_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "lock")
        self._ward_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "ward")
        self._key_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "key")
        self._turn_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "key_turn")
        self._lift_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "key_lift")
        self._turn_qpos = m.jnt_qposadr[self._turn_joint]
        self._lift_qpos = m.jnt_qposadr[self._lift_joint]
        self._bow_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "bow")
        extra = dict(self.config.extra)
        self._stop_range = tuple(float(v) * DEG for v in extra.pop("stop_deg", (45.0, 90.0)))
        self._slot_yaw_range = float(extra.pop("slot_yaw_deg", 45.0)) * DEG
        self._start_range = tuple(float(v) * DEG for v in extra.pop("start_deg", (0.0, 10.0)))
        self._housing_xy = float(extra.pop("housing_xy", 0.03))
        if extra:
            raise ValueError(
                f"unknown config.extra keys for PullOutKey: {sorted(extra)}; "
                "known: housing_xy, slot_yaw_deg, start_deg, stop_deg"
            )
        if not (self._start_range[1] < self._stop_range[0] and self._stop_range[0] <= self._stop_range[1]):
            raise ValueError(
                f"need start_deg high < stop_deg low <= stop_deg high; got start {self._start_range}, "
                f"stop {self._stop_range} (rad)"
            )
        self.stop_angle = float(self._stop_range[1])
        self.start_angle = 0.0
        self.slot_yaw = 0.0

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        rng = self.np_random
        m = self.model
        xy = rng.uniform(-self._housing_xy, self._housing_xy, 2)
        self.slot_yaw = float(rng.uniform(-self._slot_yaw_range, self._slot_yaw_range))
        self.start_angle = float(rng.uniform(*self._start_range))
        self.stop_angle = float(rng.uniform(*self._stop_range))
        hand_xy = rng.uniform(-0.03, 0.03, 2)
        hand_z = rng.uniform(0.09, 0.12)
        hand_yaw = rng.uniform(-20.0, 20.0) * DEG

        m.body_pos[self._lock_body] = [xy[0], xy[1], 0.0]
        m.body_quat[self._lock_body] = yaw_quat(self.slot_yaw)
        m.body_quat[self._ward_body] = yaw_quat(self.stop_angle)
        m.jnt_range[self._turn_joint] = [-5.0 * DEG, self.stop_angle]
        self.data.qpos[self._turn_qpos] = self.start_angle
        self.data.qpos[self._lift_qpos] = 0.0

        bow = np.array([xy[0], xy[1], HOUSING_TOP + BOW_HEIGHT])
        self.set_hand_pose(bow + np.array([hand_xy[0], hand_xy[1], hand_z]), yaw_quat(hand_yaw), 0.09)

    def _grasped(self) -> bool:
        left, right = self.pads_touching({self._bow_geom})
        return left and right

    @property
    def key_turn(self) -> float:
        return float(self.data.qpos[self._turn_qpos])

    @property
    def key_lift(self) -> float:
        return float(self.data.qpos[self._lift_qpos])

    def bow_pos(self) -> np.ndarray:
        return self.data.xpos[self._key_body] + self.data.xmat[self._key_body].reshape(3, 3) @ [0.0, 0.0, BOW_HEIGHT]

    def _is_success(self) -> bool:
        return self.key_lift >= WITHDRAWN and self._grasped()

    def _dense_reward(self) -> float:
        reach = np.exp(-np.linalg.norm(self.hand_pos - self.bow_pos()) / 0.03)
        grasp = 1.0 if self._grasped() else 0.0
        turn = np.clip((self.key_turn - self.start_angle) / (self.stop_angle - self.start_angle), 0.0, 1.0)
        lift = np.clip(self.key_lift / WITHDRAWN, 0.0, 1.0)
        return float(0.2 * reach + 0.2 * grasp + 0.3 * turn + 0.3 * grasp * lift)

    def privileged_state(self) -> dict:
        left, right = self.pads_touching({self._bow_geom})
        return {
            "bow_pos": self.bow_pos(),
            "key_yaw": np.array([self.slot_yaw + self.key_turn]),  # world yaw of the bow's long side
            "key_turn": np.array([self.key_turn]),
            "key_lift": np.array([self.key_lift]),
            "slot_yaw": np.array([self.slot_yaw]),
            "start_angle": np.array([self.start_angle]),
            "stop_angle": np.array([self.stop_angle]),
            "bow_contacts": np.array([left, right], dtype=np.float64),  # 1 where the pad touches the bow
        }
