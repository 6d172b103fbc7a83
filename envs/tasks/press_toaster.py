"""Press toaster: press a spring-loaded lever down until it latches at a depth only touch reveals, then let go."""

from __future__ import annotations

import mujoco
import numpy as np

from envs.base import VisuoTactileEnv

#: Height of the lever's knob centre above the table at rest (q = 0), m (``press_toaster.xml``).
KNOB_HEIGHT = 0.15
#: The knob's centre, outside the housing's -x face: its x offset from the toaster's centre, m.
KNOB_X = -0.06
#: Radius of the knob (a capsule across the pad), m.
KNOB_RADIUS = 0.004
#: How far (m) the lever travels past the latch before it meets the hidden stop.
OVERTRAVEL = 0.0045
#: Force (N) on the stop above which the toaster counts as over-pressed, i.e. jammed.
JAM_FORCE = 2.0
#: The lever counts as latched when it is held at least this deep (m) below the latch's depth less
#: ``LATCH_TOLERANCE`` with no pad on it and at rest (|velocity| below ``REST_SPEED`` m/s).
LATCH_TOLERANCE = 0.0015
REST_SPEED = 0.01
#: Catch ball x in the toaster's frame (m) at its slide's zero (``press_toaster.xml``).
CATCH_X = -0.0075
#: The catch ball's slide position (m) with the ball on the carriage's face at reset (the lever's
#: play then lets it in to about 1.5 mm), and the position above which it counts as in over the
#: catch (the tooth pushes it out to about 0).
CATCH_CONTACT = 0.0005
CATCH_IN = 0.001
#: One stroke: how far (m) the lever may rise above the deepest point of its press before it has
#: latched (the action noise's jitter lifts a pressing pad, and the lever with it, by up to about
#: 2.2 mm in the expert's episodes of seeds 0-99); rising further spends the press (``released_early``).
STROKE_SLACK = 0.003

def hand_quat_pointing_x() -> np.ndarray:
    """The hand's orientation: fingers pointing along world +x, closing along world z (the left pad
    on top, facing down)."""
    rot = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # columns: hand x, y, z in the world
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    return quat


HAND_QUAT = hand_quat_pointing_x()


class PressToasterEnv(VisuoTactileEnv):
    """Press a toaster's spring-loaded lever down until it latches, then release it; over-pressing jams it.

    ## Description
    A toaster (8 x 11 x 17 cm, opaque) stands on the table. On its -x side a lever sticks out of a
    vertical slot: a black knob (a capsule 8 mm long across the pad, radius 4 mm, 20 mm outside the
    housing) on an arm that runs into the housing, where it carries the carriage. The lever slides
    straight down (``lever`` joint, depth q from its rest, 0.15 m above the table) against a 100 N/m
    return spring with no preload (1 N at 10 mm, 3 N at 30 mm). Inside the housing, all hidden
    geometry (group 3, never rendered):

    - the **latch**: a tooth on the carriage (a 35°-turned box whose edge protrudes 1.5 mm) and a
      spring ball fixed in the housing at the hidden depth ``latch_depth_mm`` (a 2 mm ball on a
      horizontal slide, 2000 N/m, pressed with about 4 N onto the carriage). Pressing down, the
      tooth's ramp pushes the ball out over the last 3 mm before the latch: a resistance of up to
      about 4 N on top of the spring (measured, noise-free at 1 mm a step: 5.6 N in all at an 18 mm
      latch, 1.7 N of it the spring). About 1 mm before the latch's depth the tooth's edge passes
      the ball's centre and the ball snaps in over the catch face: the resistance vanishes at once
      and the ball throws the lever about 3 mm on, ahead of the pad (the click: 5.6 N falls to 1.7
      N; at an 8 mm latch 4.5 N to 0, the knob leaving the pad for a step). The ball's push on the
      carriage is horizontal, along the pad's rows: the lever rides on 1.5 mm of play along x
      (``lever_play``, centred by 5000 N/m), so as the ramp compresses the ball the knob is pushed
      along the pad (its friction holds it: shear), and at the click it springs back. From
      then on the catch face holds the lever up: released, the lever stays down, about 2 mm past
      the latch's depth. A press that stops short of the click springs back (to within about 2 mm
      of the rest: the ball's friction on the carriage holds the last of it);
    - the **stop**: the lever's travel ends ``OVERTRAVEL`` = 4.5 mm past the latch (the joint's
      upper limit, set at reset). Pressing on it with more than ``JAM_FORCE`` = 2 N (``jointlimitfrc``
      after each step's physics) over-presses the toaster: it jams for the rest of the episode and
      success is impossible.

    **One stroke (the documented constraint).** The toaster takes one press: before the lever has
    latched it may rise at most ``STROKE_SLACK`` = 3 mm above the deepest point it has been pressed
    to (its depth read after each step's physics). Rising further (a press let go, or backed off,
    short of the click) latches ``released_early`` for the rest of the episode: success is then
    impossible, and the dense reward is 0. It stands for the way a toaster's lever is worked, one
    firm stroke down to the catch, and for toasters whose lever works the power switch on its way
    down (a lever let back up before it catches switches the toaster off again: the cycle is
    cancelled). It closes the touch-blind route of probing: pressing a little deeper each time,
    letting go, and watching whether the lever stays down, which the camera sees plainly (a lever
    that springs back rises by the whole press; a latched one stays 2 mm past the latch). The
    slack is above the action noise's jitter of a pressing hand (before the latch, at most 2.2 mm
    in the expert's successful episodes of seeds 0-99).

    The gripper, turned so that its fingers point along +x and close vertically, is fully open (the
    pads 9 cm apart around the knob) and presses the knob down with the upper pad (the left one):
    the press force is that pad's normal force, its imprint a short bar with rounded ends (about
    0.5 mm deep at 1.5 N, 1.2 mm at the ramp's peak). Fully open, the upper finger bears on its joint
    limit rather than on its position servo.

    ## Action and observation
    As in ``envs.base`` (7-d delta end-effector action; ``rgb``, tactile images, indentation maps,
    shear fields, 22-d ``proprio``); nothing task-specific.

    ## Starting state (uniform distributions, drawn in this order)
    | variable (``ranges`` key) | range | units | seen by the camera? | revealed by |
    |---|---|---|---|---|
    | toaster centre x (``toaster_x``) | ±0.03 | m | yes | camera |
    | toaster centre y (``toaster_y``) | ±0.03 | m | yes | camera |
    | hand start from the knob, along -x (``hand_back``) | 0.04-0.07 | m | yes | proprio |
    | hand start beside the knob (``hand_dy``) | ±0.03 | m | yes | proprio |
    | hand start above the knob (``hand_dz``) | 0.03-0.06 | m | yes | proprio |
    | **latch depth** (``latch_depth_mm``) | 8-30 | mm | **no** (hidden geoms) | touch, see below |

    ``config.extra[key] = (low, high)`` overrides the range of any key of the table, in its units
    (unknown keys are refused); ``hidden_variables = ("latch_depth_mm",)``. The latch depth must lie
    in [4, 34] mm (the carriage's travel), else ``ValueError``. The hand starts open (9 cm), turned
    as above.

    ## Hidden variable and the signal that reveals it
    The ball and the tooth are invisible in ``rgb`` (the same seed renders the same first image for
    every latch depth) and the lever looks the same until it latches. Touch shows the latch: the
    upper pad's indentation (its total, ``k A_px sum(depth)``, is the press force by the gel's
    material model, ``envs.tactile``) rises with the spring, rises faster on the ramp, and falls by
    more than 40 % within two steps of the click, while the snapping lever runs ahead of the pad
    (``tests/envs/test_press_toaster.py``). The shear field along the rows (``tactile_shear_left``
    [..., 1], mean inside the contact) is zero on the spring alone, grows on the ramp (0.09 mm at an
    8 mm latch, 0.13 mm at 18 mm) and falls back at the click (to 0, or past it to -0.13 mm): a
    shear event, small beside the drop of indentation (under the collection's action noise the
    pad's jitter slides the knob too, and that slip dominates the shear field). Without touch,
    seeing the lever at the camera's resolution, a policy can only press to a depth chosen from the
    prior, once (one stroke, above; "Measured" says what the lever's exact depth reveals): a press
    that stops short of the click springs back, one that goes past the latch by more than the
    stop's 4.5 mm jams, so a blind press succeeds for a window of about 5.5 mm of the 22 mm range.

    The scripted expert (``envs.experts.press_toaster``) never reads the latch: it presses slowly
    until it feels the drop, then lifts off. Fed no touch it presses to the prior's best depth, as
    the touch-blind expert does. Left open: ``proprio`` carries the press force in two small
    signals, the gap (the upper finger's joint limit gives about 0.25 mm per N: the click narrows
    the gap by about 1 mm) and the arm's tracking error (measured minus commanded pose, about 20
    N/mm: 0.2 mm); a policy that resolves them could find the latch without touch.

    ## Success
    The lever latched (held at least ``latch_depth - 1.5 mm`` deep, at rest, with neither pad on
    the knob), the toaster not jammed and the press not released early.

    ## Episode end
    ``terminated`` on success; truncated after 100 steps (5 s) by the registered ``TimeLimit``. A
    jammed toaster or a press released early does not end the episode; it cannot succeed and earns
    no dense reward.

    ## Dense reward (``reward_type="dense"``), in [0, 1]
    ``0.2 * exp(-d / 0.03) + 0.2 * press + 0.4 * clip(q / latch_depth, 0, 1) + 0.2 * latched``
    (0 once jammed or released early), with d the distance from the upper (left) pad's centre to
    the knob's top, ``press`` 1 while a pad touches the knob, q the lever's depth, ``latched`` 1
    once the ball holds the lever (its depth at least ``latch_depth - 1.5 mm`` with the ball in
    over the catch: its slide past ``CATCH_IN``).

    ## Measured (seeds 0-99, default config, expert noise 0.1; ``python -m recipes.blind_ceiling``)
    At ``91800d9`` (``--tasks PressToaster --experts full blind fed-blank``): full expert 98 % [93,
    99]; touch-blind expert 31 % [23, 41], the blind ceiling; the full expert fed
    ``envs.blank_touch``: 31 % [23, 41]. The one-stroke rule costs the full expert nothing: over
    seeds 100-299 (``--experts full --seed 100 --episodes 200``) it succeeds on the same 193
    episodes with and without it (96 % [93, 98]). The touch-blind probe that the rule closes (as
    the touch-blind expert up to the press, then: press 3 mm deeper each time, from 8 mm below the
    pad's first contact, back the hand off 4 mm, and stop when the lever's depth, which the camera
    sees, shows that the knob stayed down) succeeded on 89 % of seeds 0-99 before the rule and on
    5 % with it. Left open, below the camera's resolution (about 6 mm per pixel at the knob, 64 px):
    the lever's exact depth (``privileged_state``) against the hand's measured pose shows the click.
    The same probe backing off within the slack (2 mm, or 1.5 mm with 2 mm steps) still succeeds on
    47 % or 58 %; a single stroke at 1 mm a step that lifts off 1 mm after the knob has run 0.5 mm
    ahead of the hand in one step (the ball's throw and the gel's release at the click) succeeds on
    93 % (0.7 mm: 92 %, 1 mm: 75 %). A policy that resolves the lever to a tenth of a pixel could
    find the latch without touch; the blind ceiling above is that of the camera's resolution.

    ## Version history
    v1: initial release (after VT-MUSE's real-robot Press Toaster task); measured at ``a6870e6``:
    touch-blind expert 31 %, full expert 98 %, fed ``blank_touch`` 31 %. Still v1: the one-stroke
    rule (``released_early``, ``STROKE_SLACK``) added at ``91800d9``: it fails only presses let go
    short of the latch, which no expert makes, so the experts' figures did not change.
    """

    xml_file = "press_toaster.xml"
    workspace_low = np.array([-0.25, -0.25, 0.03])
    ranges = {
        "toaster_x": (-0.03, 0.03),
        "toaster_y": (-0.03, 0.03),
        "hand_back": (0.04, 0.07),
        "hand_dy": (-0.03, 0.03),
        "hand_dz": (0.03, 0.06),
        "latch_depth_mm": (8.0, 30.0),
    }
    hidden_variables = ("latch_depth_mm",)

    def __init__(self, config=None, render_mode=None, **overrides):
        super().__init__(config, render_mode, **overrides)
        lo, hi = self.ranges["latch_depth_mm"]
        if not (4.0 <= lo and hi <= 34.0):
            raise ValueError(
                f"PressToaster's latch_depth_mm must lie in [4, 34] mm (the carriage's travel); found {(lo, hi)}: "
                f"narrow config.extra['latch_depth_mm']"
            )
        m = self.model
        self._toaster_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "toaster")
        self._catch_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "catch")
        self._lever_body = self._id(mujoco.mjtObj.mjOBJ_BODY, "lever")
        lever = self._id(mujoco.mjtObj.mjOBJ_JOINT, "lever")
        catch = self._id(mujoco.mjtObj.mjOBJ_JOINT, "catch")
        self._lever_joint = lever
        self._lever_qpos, self._lever_qvel = m.jnt_qposadr[lever], m.jnt_dofadr[lever]
        self._catch_qpos = m.jnt_qposadr[catch]
        self._knob_geom = self._id(mujoco.mjtObj.mjOBJ_GEOM, "knob")
        self._stop_force = m.sensor_adr[self._id(mujoco.mjtObj.mjOBJ_SENSOR, "stop_force")]
        self.latch_depth = 1e-3 * hi
        self.jammed = False
        self.released_early = False
        self._deepest = 0.0  # the lever's deepest depth (m) so far; None once it has latched

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        s, m = self.sample, self.model
        self.latch_depth = 1e-3 * s["latch_depth_mm"]
        self.jammed = False
        self.released_early = False
        self._deepest = 0.0
        m.body_pos[self._toaster_body] = [s["toaster_x"], s["toaster_y"], 0.0]
        m.body_pos[self._catch_body] = [CATCH_X, 0.0, KNOB_HEIGHT - self.latch_depth]
        m.jnt_range[self._lever_joint, 1] = self.latch_depth + OVERTRAVEL
        self.data.qpos[self._lever_qpos] = 0.0
        self.data.qpos[self._catch_qpos] = CATCH_CONTACT
        knob = self.knob_rest()
        hand = knob + np.array([-s["hand_back"], s["hand_dy"], s["hand_dz"]])
        self.set_hand_pose(hand, HAND_QUAT, 0.09)

    def knob_rest(self) -> np.ndarray:
        """The knob's centre with the lever at rest (m, world)."""
        return np.array([self.sample["toaster_x"] + KNOB_X, self.sample["toaster_y"], KNOB_HEIGHT])

    @property
    def lever_depth(self) -> float:
        """The lever's depth below its rest, m."""
        return float(self.data.qpos[self._lever_qpos])

    def knob_pos(self) -> np.ndarray:
        return self.data.xpos[self._lever_body].copy()

    def _pressed(self) -> bool:
        left, right = self.pads_touching({self._knob_geom})
        return left or right

    def _update_jam(self) -> None:
        """Latch ``jammed`` when the lever was pressed onto its stop in the last physics step."""
        # (The sensor reads either limit; only the bottom stop, past the latch, jams.)
        force = abs(float(self.data.sensordata[self._stop_force]))
        if not self.jammed and self.lever_depth > self.latch_depth and force > JAM_FORCE:
            self.jammed = True

    def _update_stroke(self) -> None:
        """Latch ``released_early`` when the lever, not yet latched, has risen more than ``STROKE_SLACK``
        above its deepest depth so far (one stroke); the rule ends once the lever has latched."""
        if self._deepest is None:
            return
        if self._latched():
            self._deepest = None
            return
        self._deepest = max(self._deepest, self.lever_depth)
        if self.lever_depth < self._deepest - STROKE_SLACK:
            self.released_early = True

    def _latched(self) -> bool:
        """The ball holds the lever: deep enough, with the ball in over the catch (not pushed out)."""
        return self.lever_depth >= self.latch_depth - LATCH_TOLERANCE and float(self.data.qpos[self._catch_qpos]) > CATCH_IN

    def _is_success(self) -> bool:
        # Called once per step right after the physics (and at reset): the jam and the stroke are latched first.
        self._update_jam()
        self._update_stroke()
        at_rest = abs(float(self.data.qvel[self._lever_qvel])) < REST_SPEED
        return not self.jammed and not self.released_early and at_rest and self._latched() and not self._pressed()

    def _dense_reward(self) -> float:
        if self.jammed or self.released_early:
            return 0.0
        top = self.knob_pos() + np.array([0.0, 0.0, KNOB_RADIUS])
        reach = np.exp(-np.linalg.norm(self.data.geom_xpos[self.pads["left"].geom_id] - top) / 0.03)
        press = 1.0 if self._pressed() else 0.0
        depth = np.clip(self.lever_depth / self.latch_depth, 0.0, 1.0)
        return float(0.2 * reach + 0.2 * press + 0.4 * depth + 0.2 * self._latched())

    def privileged_state(self) -> dict:
        """What the camera sees: the toaster's position, the knob's rest and current position and the
        lever's depth. Never the latch, the jam nor the stroke's state."""
        return {
            "toaster_pos": self.data.xpos[self._toaster_body].copy(),
            "knob_rest": self.knob_rest(),
            "knob_pos": self.knob_pos(),
            "lever_depth": np.array([self.lever_depth]),
        }
