"""Pull-out drawer: pinch a drawer's handle and pull the drawer open, squeezing no harder than the pull needs."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import rotvec_to_quat

DEG = np.pi / 180.0

#: Opening (m) at which the drawer counts as pulled out (the slide's end stop is at 0.10 m).
OPEN_TARGET = 0.06
#: Friction coefficient of the pads on the handle (the handle's ``priority`` sets it, pull_out_drawer.xml).
HANDLE_FRICTION = 0.5
#: Half thickness (m) of the handle, across the pads.
HANDLE_HALF_THICKNESS = 0.020
#: The handle's centre relative to the cabinet's frame (front face centre at the table), m.
HANDLE_OFFSET = np.array([0.0, -0.030, 0.060])
#: The squeeze (N) allowed before any pull.
SQUEEZE_FLOOR = 2.0
#: The squeeze may exceed the one that holds the largest pull carried so far by this factor (the
#: safety margin of human grip-load coupling, 1.2-1.5 in Johansson & Westling 1984).
SQUEEZE_RATIO = 1.4
#: Control steps (0.25 s) over which the squeeze is averaged before it is compared with its limit:
#: a sustained squeeze, not the impacts of a slipping contact.
SQUEEZE_WINDOW = 5


class PullOutDrawerEnv(VisuoTactileEnv):
    """Pinch a drawer's handle and pull the drawer out; its runners' friction is hidden, and the squeeze
    must follow the load it carries.

    ## Description
    A cabinet (16 x 14 x 10 cm, open at the front) stands on the table facing the camera; its drawer
    slides out towards the camera (a slide joint, 0 to 0.10 m, a hard end stop at 0.10 m). The
    drawer's handle is a hard lacquered block on its front, 40 mm wide, 40 mm deep and 24 mm tall,
    its centre 6 cm above the table, on a mount with a little play (2 mm sideways and vertically, 5°
    of tilt, on soft springs: it follows the hand's wobble instead of being dragged across the
    pads). The gripper pinches the block from above, the fingers closing across its width, so the
    pull (along world -y) runs along the pads' x axis: the pads hold the drawer by friction alone
    (MuJoCo's contacts, friction 0.5; the handle's ``priority`` makes its stiff contact those of
    the pads). The drawer weighs 0.6 kg; its runners resist with a Coulomb friction (the slide's
    ``frictionloss``, the hidden variable) plus 2 N s/m of damping.

    Grip. Each finger servo squeezes with ``1500 N/m x`` its position error, so the squeeze is set
    by the gripper command relative to the block: ``squeeze = 1500 * (gap / 2 - half_command)`` N
    per pad, at most about 29 N (fully closed on the 40 mm block). The pinch holds a pull of up to
    ``2 * 0.5 * squeeze`` before it slips; near that limit MuJoCo's soft friction lets the handle
    creep in the pads.

    **Over-squeeze (the documented constraint).** The squeeze must follow the load, as a careful
    human grasp does (grip-load coupling; Johansson & Westling 1984 measured a safety margin of
    1.2-1.5 over the slip limit). The squeeze, the smaller of the two pads' measured normal forces
    (``pads[side].normal_force``; the excess of one over the other pushes the handle onto its
    mount, not into it), averaged over the last ``SQUEEZE_WINDOW`` = 5 steps (0.25 s), may never
    exceed ``SQUEEZE_FLOOR + SQUEEZE_RATIO * peak_load / (2 * 0.5)`` = 2 N + 1.4 x the squeeze that
    holds the largest pull the runners have resisted so far (``peak_load``: their friction force on
    the slide, the ``frictionloss`` constraint row, read right after each step's physics). It
    stands for a handle (or any object) that a needlessly hard squeeze damages: a grasp that does
    not know the load must start light and squeeze harder only as the pull grows. Exceeding it
    latches ``over_squeezed`` for the rest of the episode: success is then impossible, and the
    dense reward is 0. (The check needs the pads' forces: it is off with ``tactile=False``, for
    benchmarks only.)

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    shear fields, 22-d ``proprio``); nothing task-specific.

    ## Starting state (uniform distributions, drawn in this order)
    | variable (``ranges`` key) | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | cabinet front centre x (``cabinet_x``) | ±0.04 | m | yes | camera |
    | cabinet front centre y (``cabinet_y``) | 0-0.04 | m | yes | camera |
    | hand start beside the handle's centre (``hand_dx``, ``hand_dy``) | ±0.03, ±0.02 | m | yes | proprio |
    | hand start height above the handle's centre (``hand_dz``) | 0.07-0.10 | m | yes | proprio |
    | hand start yaw from the grasp's (``hand_yaw_deg``) | ±15 | deg | yes | proprio |
    | **runners' friction, log2 of newtons** (``friction_log2``) | 1.6-4.75 (3.0-27 N) | log2 N | **no** | touch, see below |

    The friction is drawn log-uniformly (uniformly in ``friction_log2``): a light drawer and a stiff
    one differ 9x, and each factor of the range is as likely. ``config.extra[key] = (low, high)``
    overrides any range of the table (unknown keys are refused); the friction must stay within
    ``[-2, 4.75]`` (at most 27 N: the firmest pinch holds 29 N), else ``ValueError``;
    ``hidden_variables = ("friction_log2",)``. The hand starts open (9 cm), pointing down.

    ## Hidden variable and the signal that reveals it
    The friction is a property of the runners inside the cabinet: the same seed renders the same
    first image for every friction, and the drawer does not move before it is pulled. Touch reveals
    it as soon as the pull starts, before the drawer has moved far enough for the 64 px camera (about
    6 mm per pixel at the drawer) to see whether it follows the hand. In the shear fields
    (``tactile_shear_*``, [..., 0], positive on both pads while pulling): a handle that slips in a
    pinch too light for its drawer moves the markers by about as much as the hand moves (over 1 mm
    in the first step of a 2 mm-a-step pull, until the field saturates at 1.5 mm), while a held one
    creeps by a few hundredths of a millimetre a step. A touch-blind grasp must choose its squeeze
    without knowing the load: too light slips off a stiff drawer (the pads slide off the handle and
    the drawer stays), too firm over-squeezes a light one.

    The scripted expert (``envs.experts.pull_out_drawer``) never reads the friction: it closes
    lightly (1.5 N), pulls slowly, and squeezes 20 % harder on every step the markers run ahead of
    the hand's creep (letting go for a step when the field nears its limit, so that it re-anchors);
    held for 3 steps, it pulls fast. Fed no touch (``envs.blank_touch``: no contact felt) it falls
    back to its prior, as the touch-blind expert (``touch=False``) does from the start: squeeze to
    1.25 x the squeeze that holds the prior's middle drawer (9 N), then pull; that holds drawers of
    up to about 11 N and over-squeezes those under about 6.6 N (2 N + 1.4 x 6.6 N = 11.25 N): about a
    quarter of the log-uniform range. Left open: the position-controlled hand lags
    its target by the load (``proprio``'s commanded minus measured position, about 0.05 mm per
    newton: 1.4 mm at 27 N), and the drawer's exact opening (``privileged_state``) shows a slip long
    before a 64 px camera can; a policy that reads either at that precision could regulate the
    squeeze without touch.

    ## Success
    The drawer's opening ``>= 0.06`` m with the handle touching both pads and no over-squeeze.

    ## Episode end
    ``terminated`` on success; truncated after 120 steps (6 s) by the registered ``TimeLimit``. An
    over-squeeze does not end the episode (the hook's contract has no failure termination); it
    cannot succeed and earns no dense reward.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.03) + 0.2 * grasp + 0.6 * grasp * open`` (0 once over-squeezed), with d the
    distance from the tool centre point to the handle's centre, ``grasp`` 1 while the handle touches
    both pads and ``open = clip(opening / 0.06, 0, 1)``.

    ## Measured (seeds 0-99, default config, expert noise 0.1; ``python -m recipes.blind_ceiling``)
    At ``2c95a79`` (``--tasks PullOutDrawer --experts full blind fed-blank``): full expert 98 %
    [93, 99]; touch-blind expert 14 % [9, 22], the blind ceiling (it succeeds only on drawers of
    about 6.6-11 N); the full expert fed ``envs.blank_touch``: 13 % [8, 21]. No fixed squeeze does
    better without touch: the touch-blind expert with its squeeze set to 5, 8, 11.25, 14, 18 or 24 N
    succeeds on 6, 13, 14, 14, 11 and 13 % of seeds 0-99 (the light ones slip off stiff drawers, the
    firm ones over-squeeze light ones). The expert is tuned at the collection's action noise (0.1):
    noise-free it can settle into a slip-and-re-anchor cycle on stiff drawers and run out of time.

    ## Version history
    v1: initial release, on the suite-v1 standards (position-controlled arm, one gel, shear,
    hidden variables as data).
    """

    xml_file = "pull_out_drawer.xml"
    workspace_low = np.array([-0.25, -0.25, 0.02])
    workspace_high = np.array([0.25, 0.25, 0.35])
    ranges = {
        "cabinet_x": (-0.04, 0.04),
        "cabinet_y": (0.0, 0.04),
        "hand_dx": (-0.03, 0.03),
        "hand_dy": (-0.02, 0.02),
        "hand_dz": (0.07, 0.10),
        "hand_yaw_deg": (-15.0, 15.0),
        "friction_log2": (1.6, 4.75),
    }
    hidden_variables = ("friction_log2",)

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        lo, hi = self.ranges["friction_log2"]
        if lo < -2.0 or hi > 4.75:
            raise ValueError(
                f"config.extra['friction_log2'] must lie within [-2, 4.75] (0.25-27 N: the firmest pinch holds "
                f"29 N); got {(lo, hi)}"
            )
        m = self.model
        self._cabinet = self._id(mujoco.mjtObj.mjOBJ_BODY, "cabinet")
        joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "drawer")
        self._drawer_qpos = m.jnt_qposadr[joint]
        self._drawer_dof = m.jnt_dofadr[joint]
        self._handle_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "handle")
        self.friction = 2.0 ** hi
        self.peak_load = 0.0
        self.runner_load = 0.0
        self.over_squeezed = False
        self._squeezes: list[float] = []
        self._checked_time = -1.0

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s = self.sample
        self.friction = 2.0 ** s["friction_log2"]
        self.model.dof_frictionloss[self._drawer_dof] = self.friction
        self.model.body_pos[self._cabinet] = [s["cabinet_x"], s["cabinet_y"], 0.0]
        self.data.qpos[self._drawer_qpos] = 0.0
        self.peak_load = 0.0
        self.over_squeezed = False
        self._squeezes = []
        self._checked_time = -1.0
        handle = self.model.body_pos[self._cabinet] + HANDLE_OFFSET
        hand = handle + np.array([s["hand_dx"], s["hand_dy"], s["hand_dz"]])
        self.set_hand_pose(hand, grasp_quat(s["hand_yaw_deg"] * DEG), 0.09)

    @property
    def opening(self) -> float:
        """How far the drawer is out (m, 0 = closed)."""
        return float(self.data.qpos[self._drawer_qpos])

    def handle_pos(self) -> np.ndarray:
        """The handle's centre (world, m)."""
        return self.data.geom_xpos[self._handle_geom].copy()

    def squeeze(self) -> float:
        """The squeeze on the handle (N): the smaller of the two pads' measured normal forces (the
        excess of one over the other pushes the handle sideways onto its mount, not into the fin)."""
        return min(self.pads["left"].normal_force, self.pads["right"].normal_force)

    def squeeze_limit(self) -> float:
        """The largest squeeze (N) the over-squeeze constraint allows now."""
        return SQUEEZE_FLOOR + SQUEEZE_RATIO * self.peak_load / (2.0 * HANDLE_FRICTION)

    def _capture_touch(self, reset: bool = False) -> None:
        """The base's force capture, plus the runners' friction force on the drawer (N, at most
        the friction: the slide's frictionloss constraint row), read at the same instant (right
        after the sub-steps; the geometry sync that follows clears the constraint rows)."""
        super()._capture_touch(reset)
        d = self.data
        rows = np.flatnonzero((d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
                              & (d.efc_id[: d.nefc] == self._drawer_dof))
        self.runner_load = float(abs(d.efc_force[rows[0]])) if rows.size else 0.0

    def _update_squeeze(self) -> None:
        """Track the largest load and latch ``over_squeezed``, once per simulated instant."""
        if self.data.time == self._checked_time:
            return
        self._checked_time = float(self.data.time)
        self.peak_load = max(self.peak_load, self.runner_load)
        if not self.config.tactile:  # (benchmarks only: no pad forces are measured)
            return
        self._squeezes = [*self._squeezes[1 - SQUEEZE_WINDOW :], self.squeeze()]
        if sum(self._squeezes) / len(self._squeezes) > self.squeeze_limit():
            self.over_squeezed = True

    def _grasped(self) -> bool:
        left, right = self.pads_touching({self._handle_geom})
        return left and right

    def _is_success(self) -> bool:
        # The base calls this once per step right after the physics (and at reset): the
        # over-squeeze is latched here, from the forces of the last physics step.
        self._update_squeeze()
        return self.opening >= OPEN_TARGET and not self.over_squeezed and self._grasped()

    def _dense_reward(self) -> float:
        self._update_squeeze()
        if self.over_squeezed:
            return 0.0
        reach = np.exp(-np.linalg.norm(self.hand_pos - self.handle_pos()) / 0.03)
        grasp = 1.0 if self._grasped() else 0.0
        opened = np.clip(self.opening / OPEN_TARGET, 0.0, 1.0)
        return float(0.2 * reach + 0.2 * grasp + 0.6 * grasp * opened)

    def privileged_state(self) -> dict:
        """What the camera sees: the handle's centre, the cabinet's front centre and the drawer's
        opening. Never the friction, the load or the over-squeeze."""
        return {
            "handle_pos": self.handle_pos(),
            "cabinet_pos": self.model.body_pos[self._cabinet].copy(),
            "opening": np.array([self.opening]),
        }


def grasp_quat(yaw_offset: float = 0.0) -> np.ndarray:
    """The hand pointing down with its fingers closing along world x (across the handle's fin),
    turned by ``yaw_offset`` rad about world z."""
    return rotvec_to_quat(np.array([0.0, 0.0, np.pi / 2 + yaw_offset]))
