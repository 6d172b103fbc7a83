"""Pull-out key: turn a key until its detent clicks, then withdraw it (after UniVTAC)."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv

DEG = np.pi / 180.0

#: Height of the bow's centre above the key's frame (the housing's top face) at key_lift = 0, m.
BOW_HEIGHT = 0.016
#: Height of the housing's top face above the table, m.
HOUSING_TOP = 0.045
#: key_lift (m) at which the key counts as withdrawn: its blade's tip is 5 mm above the housing.
WITHDRAWN = 0.045
#: The key's end stop (deg from the keyway): the hinge's upper limit (``pull_out_key.xml``).
END_STOP_DEG = 105.0
#: Half width (deg) of the key angles around the detent at which the ridge touches the plunger.
RIDGE_HALF_WIDTH_DEG = 8.0
#: Upward load (N) on the ward above which the key counts as forced, i.e. jammed.
JAM_FORCE = 1.5
#: Torque (N m) on the end stop above which the key counts as over-twisted, i.e. jammed.
JAM_TORQUE = 0.01


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion of a rotation by ``yaw`` rad about world z."""
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])


class PullOutKeyEnv(VisuoTactileEnv):
    """Turn a key to a detent that only touch reveals, and pull it out; forcing the key jams it.

    ## Description
    A lock housing (5 x 5 x 4.5 cm, opaque) stands on the table with a key in its keyway. The
    key's head, a small plastic block 10 mm wide, 8 mm thick and 12 mm tall (smaller than the gel
    pads' 14.3 x 18.6 mm, so that its edges show in the tactile images), stands on the blade with
    its centre 16 mm above the housing's top face. The key turns freely about the vertical axis
    (counter-clockwise seen from above, positive about world z) from its start angle over
    [-5°, 105°] from the keyway; 105° is a hard end stop. Inside the housing, all hidden geometry
    (group 3, never rendered):

    - the **ward**: two plates 5 mm above a pin on the blade, with a 4.4 mm slot between them (the
      notch) at the hidden angle ``detent_deg`` from the keyway. The key comes out only with the pin
      in the slot: within about 4° of the detent (measured: 4.1° off passes, 4.6° off does not);
      elsewhere the pin meets the plates after 5 mm of lift;
    - the **detent** at the same angle: a spring plunger (a 2 mm ball on a radial slide, 300 N/m,
      pressed with 2.4 N onto an 11 mm collar on the key) and one 0.5 mm ridge on the collar, in
      line with the pin. Turning through it, the ridge lifts the ball and the ball pushes back: a
      torque resisting the turn over the 8° before the detent (peak 13 mN m, 5° before it), zero at
      the detent (the ridge's crest under the ball), and as large a torque pushing the key on over
      the 8° after it (the release). Elsewhere the key turns against about 1-2 mN m (the ball's
      friction on the collar, the hinge's friction and damping).

    **Jam.** Forcing the key jams it for the rest of the episode (its angle and lift are then held by
    two joint equalities, and success is impossible): an upward load on the ward above
    ``JAM_FORCE`` = 1.5 N (pulling the key while the pin is under the plates) or a torque on the end
    stop above ``JAM_TORQUE`` = 10 mN m (over-twisting). Both are read from MuJoCo sensors
    (``touch`` under the plates, ``jointlimitfrc`` of the hinge) after the physics of each step.
    A held key pulled off the notch meets the plates at the pads' slip force (about 5 N): it jams.

    The gripper must pinch the head between its pads from above (fingers closing across the
    8 mm thickness), turn the hand about the vertical to the detent, and pull the key up 4.5 cm.
    Grip: fully closed on the head, the finger servos squeeze it with about 4.9 N per pad (gels
    pressed about 0.35 mm; the head's ``priority`` makes its stiff contact and its friction, 0.5,
    those of the pads' contacts), so the pads hold up to about 4.9 N along the head against the key's 0.2 N weight
    and the slide's damping (0.5 N s/m). Turning needs no friction: a block held between two
    parallel pads turns with them, up to about 25 mN m (4.9 N x 5 mm) before it tilts out of the
    grasp. The head sits on the blade with 2 mm of play along its width and its thickness,
    centred by 100 N/m springs: it follows the small lateral wobble of the pads (a fixed head
    would be dragged across the pads, and the friction of a wobbling hand would twist it between
    them as much as the detent does).

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    shear fields, 22-d ``proprio``); nothing task-specific.

    ## Starting state (uniform distributions, drawn in this order)
    | variable (``ranges`` key) | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | housing centre x (``housing_x``) | ±0.03 | m | yes | camera |
    | housing centre y (``housing_y``) | ±0.03 | m | yes | camera |
    | keyway yaw (``slot_yaw_deg``) | ±45 | deg | yes (housing, keyway mark) | camera |
    | key start angle from the keyway (``start_deg``) | 0-10 | deg | yes (the head) | camera |
    | hand start beside the head's centre (``hand_dx``, ``hand_dy``) | ±0.03 each | m | yes | proprio |
    | hand start height above the head's centre (``hand_dz``) | 0.09-0.12 | m | yes | proprio |
    | hand start yaw (``hand_yaw_deg``) | ±20 | deg | yes | proprio |
    | **detent angle from the keyway** (``detent_deg``) | 30-90 | deg | **no** (hidden geoms) | touch, see below |

    ``config.extra[key] = (low, high)`` overrides the range of any key of the table, in its units
    (unknown keys are refused); ``hidden_variables = ("detent_deg",)``. The start and the detent
    ranges must leave the key clear of the ridge at the start and the ridge inside the free range
    (``start_deg`` high + 8 <= ``detent_deg`` low, ``detent_deg`` high + 8 <= 105), else
    ``ValueError``. The hand starts open (9 cm), pointing down.

    ## Hidden variable and the signal that reveals it
    The detent is invisible in ``rgb`` (the same seed renders the same first image for every
    detent), and the key turns freely on both sides of it, so neither the camera nor the key's
    motion shows it. Touch does: the detent's torque tilts the head between the pads about the
    key's axis (about 0.06° per mN m: 0.8° at the resistance's peak, far below what the 64 px camera
    resolves, and the hand itself turns by under 0.02°), so the imprint on each pad becomes a wedge
    deeper at one side edge, at opposite edges on the two pads: the difference of the two imprints'
    slopes across the pad (columns) is the torque. Turning towards the detent it rises (the
    resistance), falls through zero at the detent and reverses (the release, the "click"). The
    shear fields (``tactile_shear_*``, [..., 0]) show the same twist with opposite signs on the two
    pads, before the key's angle differs from the hand's by a degree.

    The scripted expert (``envs.experts.pull_out_key``) never reads the detent: it turns slowly
    through the prior's range reading that slope difference, takes the detent where the
    resistance falls through its free-turning level (less a calibrated 1.1°), turns back to it
    and pulls. Fed no touch it pulls at the middle of the range, as the touch-blind expert does:
    with the jam, a blind agent gets one pull, which succeeds for about 8.5° of the 60° range.
    Sweeping while pulling jams too (grip commands 0.83-1.0, seeds 0-5: each jams or never lifts
    the key). Left open: a grip tuned so light that the detent stalls the head and opens the
    fingers (the gap is in ``proprio``) would locate it without touch; with the full grip the gap
    and the hand's velocity differ by 8 µm and 0.0003 rad/s between the detent's extremes.

    ## Success
    ``key_lift >= 0.045`` m (the blade's tip is clear of the housing; the slide ends at 0.06 m)
    with the head touching both pads and the key not jammed.

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``. A
    jammed key does not end the episode (the hook's contract has no failure termination); it
    cannot succeed and earns no dense reward.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.03) + 0.2 * grasp + 0.3 * turn + 0.3 * grasp * lift`` (0 once jammed), with d
    the distance from the tool centre point to the head's centre, ``grasp`` 1 while the head
    touches both pads, ``turn = max(0, 1 - |key angle - detent| / 30°)`` and
    ``lift = clip(key_lift / 0.045, 0, 1)``.

    ## Version history
    v0: initial release (a hidden joint-limit stop at 45-90°, the ward's notch at the stop; a
    26 mm bow covering the pad).
    v1: position-controlled arm; randomisation as data (``ranges``, hidden ``detent_deg``). The stop
    becomes a detent inside a free range (-5° to 105°): a spring plunger and a ridge, felt as
    resistance then release; the key comes out only within about 4° of it, and forcing it (pulling
    off the notch, over-twisting against the end stop) jams it. The bow becomes a 10 x 8 x 12 mm
    head, smaller than the pad, floating 2 mm on the blade. v0's blind strategy (turn 92° past the
    keyway and pull, 20/20 in v0) now jams. Measured over seeds 0-99 (noise 0.1, at ``89f4370``): touch-blind
    expert 15 %, full expert 100 %, full expert fed ``blank_touch`` 16 %
    (the expert's detent estimate is off by 0.4° rms, 2.5° at most).
    """

    xml_file = "pull_out_key.xml"
    workspace_low = np.array([-0.25, -0.25, 0.02])
    workspace_high = np.array([0.25, 0.25, 0.35])
    ranges = {
        "housing_x": (-0.03, 0.03),
        "housing_y": (-0.03, 0.03),
        "slot_yaw_deg": (-45.0, 45.0),
        "start_deg": (0.0, 10.0),
        "hand_dx": (-0.03, 0.03),
        "hand_dy": (-0.03, 0.03),
        "hand_dz": (0.09, 0.12),
        "hand_yaw_deg": (-20.0, 20.0),
        "detent_deg": (30.0, 90.0),
    }
    hidden_variables = ("detent_deg",)

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        start_hi = self.ranges["start_deg"][1]
        det_lo, det_hi = self.ranges["detent_deg"]
        if not (start_hi + RIDGE_HALF_WIDTH_DEG <= det_lo and det_hi + RIDGE_HALF_WIDTH_DEG <= END_STOP_DEG):
            raise ValueError(
                f"PullOutKey needs start_deg high + {RIDGE_HALF_WIDTH_DEG:g} <= detent_deg low and detent_deg high + "
                f"{RIDGE_HALF_WIDTH_DEG:g} <= {END_STOP_DEG:g} (the key must start clear of the ridge, and the ridge "
                f"must lie inside the free range); found start_deg {self.ranges['start_deg']}, detent_deg "
                f"{self.ranges['detent_deg']}: narrow config.extra['start_deg'] or ['detent_deg']"
            )
        m = self.model
        self._lock_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "lock")
        self._ward_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "ward")
        self._key_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "key")
        self._head_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "head")
        self._turn_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "key_turn")
        self._lift_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "key_lift")
        self._plunger_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "plunger")
        self._turn_qpos = m.jnt_qposadr[self._turn_joint]
        self._lift_qpos = m.jnt_qposadr[self._lift_joint]
        self._plunger_qpos = m.jnt_qposadr[self._plunger_joint]
        self._bow_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "bow")
        self._jam_eq = [self._id(mujoco.mjtObj.mjOBJ_EQUALITY, n) for n in ("jam_turn", "jam_lift")]
        self._ward_load = m.sensor_adr[self._id(mujoco.mjtObj.mjOBJ_SENSOR, "ward_load")]
        self._stop_torque = m.sensor_adr[self._id(mujoco.mjtObj.mjOBJ_SENSOR, "end_stop_torque")]
        self.detent = np.radians(det_hi)
        self.start_angle = 0.0
        self.slot_yaw = 0.0
        self.jammed = False

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s = self.sample
        m = self.model
        self.slot_yaw = s["slot_yaw_deg"] * DEG
        self.start_angle = s["start_deg"] * DEG
        self.detent = s["detent_deg"] * DEG
        self.jammed = False
        xy = np.array([s["housing_x"], s["housing_y"]])
        m.body_pos[self._lock_body] = [xy[0], xy[1], 0.0]
        m.body_quat[self._lock_body] = yaw_quat(self.slot_yaw)
        m.body_quat[self._ward_body] = yaw_quat(self.detent)
        self.data.qpos[self._turn_qpos] = self.start_angle
        self.data.qpos[self._lift_qpos] = 0.0
        self.data.qpos[self._plunger_qpos] = 0.0
        bow = np.array([xy[0], xy[1], HOUSING_TOP + BOW_HEIGHT])
        hand = bow + np.array([s["hand_dx"], s["hand_dy"], s["hand_dz"]])
        self.set_hand_pose(hand, yaw_quat(s["hand_yaw_deg"] * DEG), 0.09)

    def _update_jam(self) -> None:
        """Latch ``jammed`` when the key was forced in the last physics step, and hold it there."""
        if self.jammed:
            return
        load = float(self.data.sensordata[self._ward_load])
        torque = abs(float(self.data.sensordata[self._stop_torque]))
        if load > JAM_FORCE or torque > JAM_TORQUE:
            self.jammed = True
            for eq, q in zip(self._jam_eq, (self._turn_qpos, self._lift_qpos)):
                self.model.eq_data[eq, :5] = [self.data.qpos[q], 0.0, 0.0, 0.0, 0.0]
                self.data.eq_active[eq] = 1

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
        return self.data.xpos[self._head_body].copy()

    def _is_success(self) -> bool:
        # The base calls this once per step, right after the physics (and at reset): the jam is
        # latched here, from the sensors of the last physics step, before success is judged.
        self._update_jam()
        return self.key_lift >= WITHDRAWN and not self.jammed and self._grasped()

    def _dense_reward(self) -> float:
        if self.jammed:
            return 0.0
        reach = np.exp(-np.linalg.norm(self.hand_pos - self.bow_pos()) / 0.03)
        grasp = 1.0 if self._grasped() else 0.0
        turn = max(0.0, 1.0 - abs(self.key_turn - self.detent) / (30.0 * DEG))
        lift = np.clip(self.key_lift / WITHDRAWN, 0.0, 1.0)
        return float(0.2 * reach + 0.2 * grasp + 0.3 * turn + 0.3 * grasp * lift)

    def privileged_state(self) -> dict:
        """What the camera sees: the housing's position and keyway, the head's position and yaw
        ("bow"), the key's visible angle and lift. Never the detent nor the jam."""
        return {
            "housing_pos": self.data.xpos[self._lock_body].copy(),
            "slot_yaw": np.array([self.slot_yaw]),
            "bow_pos": self.bow_pos(),
            "key_yaw": np.array([self.slot_yaw + self.key_turn]),  # world yaw of the bow's long side
            "key_turn": np.array([self.key_turn]),
            "key_lift": np.array([self.key_lift]),
        }
