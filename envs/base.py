"""The template-method base of every task: a floating parallel-jaw gripper with two gel pads.

A task subclass names its MJCF file and fills in four hooks; everything else (action handling,
physics stepping, sensors, rendering, instability handling, rewards) lives here once.

Hooks a task implements:
    ``_reset_task()``      randomise the scene from ``self.np_random`` and place the gripper;
    ``_is_success()``      the task's success criterion on the current state;
    ``_dense_reward()``    the documented shaping reward in [0, 1];
    ``privileged_state()`` the simulator state a scripted expert may read (a dict of arrays).

A task declares its randomisation as data: ``ranges`` maps each randomised variable to the
(low, high) of its uniform draw, in the units of the task docstring's table, and ``hidden_variables``
names those that only touch reveals. At every reset the base draws every variable of ``ranges`` from
``self.np_random`` in the declared order into ``self.sample`` (so that overriding one never changes
another's value for the same seed), then calls ``_reset_task()``, which reads ``self.sample``.

Hidden variables are data, never observations:
    ``hidden_space``                        a ``gymnasium.spaces.Dict`` of the hidden variables;
    ``reset(seed=..., options={"hidden": {name: value}})``  sets some or all of them (validated
                                            against ``hidden_space``: unknown names or out-of-range
                                            values raise ``ValueError``);
    ``info["hidden"]``                      their values, returned by ``reset``.
``config.extra[name] = (low, high)`` overrides a range; unknown names or malformed ranges raise
``ValueError`` at construction.

Common specification (each task's docstring adds its own):

Action space ``Box(-1, 1, (7,), float32)``; values outside [-1, 1] are clipped, NaN, infinite or
wrongly shaped actions raise ``ValueError`` before the simulation is touched.

| index | meaning | scale at |a| = 1 |
|---|---|---|
| 0-2 | end-effector translation, world x, y, z | ``max_translation`` m per step (1 cm) |
| 3-5 | end-effector rotation vector, world frame | ``max_rotation`` rad per step (0.1 rad) |
| 6 | gripper: -1 fully open (9 cm), +1 fully closed | target gap ``0.001 + 0.089 * (1 - a) / 2`` m (each finger stops 0.5 mm from the centre) |

The arm is position-controlled, as a real arm's Cartesian controller is: the action moves a
commanded target pose, ``target <- clip(target + delta)`` (the rotation composed in the world frame,
``q_target <- rotvec(delta_rot) * q_target``), and the hand tracks that target through a weld to a
mocap body (static stiffness about 20 N/mm and 2 N m/deg). The target is clipped to the task's
workspace, and before each increment it is brought back to within ``MAX_TRACKING_ERROR`` (4 mm) and
``MAX_TRACKING_ROTATION`` (0.05 rad) of the measured pose: the error limit of a real controller, so
that a blocked hand's target never winds up (it pushes with about 100 N held, a few hundred newtons
for one step when driven into an obstacle at full speed). At full speed (1 cm and 0.1 rad a step)
the hand lags its target by about 3.3 mm and 0.9°, within the limit. A static load does not ratchet
the target down: under the heaviest load of any task the hand stays within 2 mm and 1° of its target
(``tests/envs/test_controller.py``). ``target_pos`` and ``target_quat`` expose the
commanded pose (what the actions integrate); ``proprio`` reports both the measured pose, as a real
arm's encoders do, and the commanded one, as a real controller's command interface does (without the
command, the expert's delta actions are not a function of the observation: the hand lags it). Each finger is a position servo (1500 N/m, at most 40 N) on its
half of the gap, so closing on an object squeezes it with a force that grows with the command.

Observation space ``Dict``:

| key | shape | dtype | meaning |
|---|---|---|---|
| ``rgb`` | (S, S, 3) | uint8 | external camera ``ext``, S = ``image_size`` (64) |
| ``tactile_left``, ``tactile_right`` | (h, w, 3) | uint8 | GelSight-style images with a 9 x 7 marker grid ((h, w) = ``tactile_shape``, 48 x 36: 18.6 mm along the finger, row 0 at the tip, x 14.3 mm across) |
| ``tactile_depth_left``, ``tactile_depth_right`` | (h, w) | float32 | gel indentation, mm (elastic-foundation gel, ``envs.tactile``); 0 = no contact |
| ``tactile_shear_left``, ``tactile_shear_right`` | (h, w, 2) | float32 | in-plane gel displacement since contact began, mm (``envs.shear``): [..., 0] along the columns (pad x), [..., 1] along the rows (towards the palm); 0 without contact |
| ``proprio`` | (22,) | float32 | see below |

``proprio``: hand position (3, m, world), hand quaternion (4, w >= 0), gap between the pads
(1, m), hand linear velocity (3, m/s, world), hand angular velocity (3, rad/s, hand frame),
gap velocity (1, m/s), commanded position (3, m, world: ``target_pos``), commanded quaternion (4,
w >= 0: ``target_quat``).

Time: ``physics_dt`` = 2 ms, ``control_hz`` = 20, so ``n_substeps`` = 25 physics steps per action.

Reward: ``reward_type="sparse"``: 1.0 on the step that succeeds, else 0.0; ``"dense"``: the task's
shaping in [0, 1] (1.0 on success). ``info["is_success"]`` every step; ``terminated`` on success.
If MuJoCo reports a divergence (NaN, infinite or huge positions, velocities or accelerations) the step returns ``truncated=True`` with
``info["sim_unstable"] = True`` and the env must be reset.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from envs.config import EnvConfig
from envs.gel_shading import GelShader
from envs.rotations import canonical, quat_error, quat_mul, rotvec_to_quat
from envs.shear import ShearFields
from envs.tactile import MAX_SHEAR_MM, GelPads, GelPadSensor

ASSETS = Path(__file__).resolve().parent / "assets"

MAX_GAP = 0.09  # m, fully open
#: The controller's error limit: the largest distance (m) and angle (rad) of the commanded target
#: from the measured pose before each increment (above the lag at full speed, 3.3 mm and 0.9 deg).
MAX_TRACKING_ERROR = 0.004
MAX_TRACKING_ROTATION = 0.05
MIN_HALF_GAP = 0.0005  # m, each finger's closest approach to the centre line
PROPRIO_DIM = 22
_DIVERGENCE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
_DIVERGENCE_INDEX = tuple(int(w) for w in _DIVERGENCE_WARNINGS)


class VisuoTactileEnv(gym.Env):
    """Base class; see the module docstring for the shared specification."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    #: MJCF file under ``envs/assets/``.
    xml_file: str = ""
    #: Workspace box (low, high) for the hand's target position, m, world frame.
    workspace_low = np.array([-0.25, -0.25, 0.0])
    workspace_high = np.array([0.25, 0.25, 0.35])
    #: Physics steps run at reset so that objects come to rest before the first observation.
    settle_steps: int = 50
    #: Randomised variables: name -> (low, high) of a uniform draw, drawn in this order at reset.
    ranges: dict[str, tuple[float, float]] = {}
    #: Names in ``ranges`` that only touch reveals (``hidden_space``, ``options["hidden"]``).
    hidden_variables: tuple[str, ...] = ()

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None, **overrides):
        if config is not None and overrides:
            raise ValueError(f"pass either config= or keyword overrides, not both (got {sorted(overrides)})")
        self.config = config if config is not None else EnvConfig(**overrides)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.model = self._build_spec().compile()
        self.model.opt.timestep = self.config.physics_dt
        self.data = mujoco.MjData(self.model)
        self._warning_number = self.data.warning.number  # a view (MuJoCo's warning counters), read every step
        self.n_substeps = self.config.n_substeps
        self.metadata = {**self.metadata, "render_fps": self.config.control_hz}

        hand_joint = self._id(mujoco.mjtObj.mjOBJ_JOINT, "hand")
        self._hand_qpos = self.model.jnt_qposadr[hand_joint]
        self._hand_qvel = self.model.jnt_dofadr[hand_joint]
        self._mocap = self.model.body_mocapid[self._id(mujoco.mjtObj.mjOBJ_BODY, "mocap")]
        fingers = [self._id(mujoco.mjtObj.mjOBJ_JOINT, f"finger_{s}") for s in ("left", "right")]
        self._finger_qpos = self.model.jnt_qposadr[fingers]
        self._finger_qvel = self.model.jnt_dofadr[fingers]
        self._finger_act = [self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, f"finger_{s}") for s in ("left", "right")]
        self._proprio_index = (int(self._hand_qpos), int(self._hand_qvel), *self._finger_qpos.tolist(), *self._finger_qvel.tolist())

        self.ranges = self._resolve_ranges(self.config.extra)
        self.hidden_space = spaces.Dict(
            {k: spaces.Box(*self.ranges[k], shape=(), dtype=np.float64) for k in self.hidden_variables}
        )
        self.sample: dict[str, float] = {}
        self._target_pos = np.zeros(3)
        self._target_quat = np.array([1.0, 0.0, 0.0, 0.0])

        cfg = self.config
        #: The two gel pads' sensors (``envs.tactile.GelPadSensor``), for their geometry: ``geom_id``,
        #: ``thickness`` (m), ``mm_per_pixel`` ((row, col) pitch of the maps), ``normal_force`` (N).
        self.pads = {
            side: GelPadSensor(self.model, f"pad_{side}", inward, cfg.tactile_shape, cfg.tactile_ray_pitch_mm)
            for side, inward in (("left", -1), ("right", +1))
        }
        self._gel = GelPads(self.model, list(self.pads.values()))
        self._tactile_keys = [(f"tactile_{side}", f"tactile_depth_{side}", f"tactile_shear_{side}") for side in self.pads]
        self._shear = ShearFields(list(self.pads.values()))
        self._shader = GelShader(cfg.tactile_shape, self.pads["left"].mm_per_pixel, cfg.tactile_noise_std)
        self._renderer = None
        self._camera = self._id(mujoco.mjtObj.mjOBJ_CAMERA, "ext")
        self.observation_space = self._make_observation_space()
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)
        self._obs = None
        self._needs_reset = True
        self._divergences = 0

    # ----------------------------------------------------------------- construction helpers
    def _build_spec(self) -> mujoco.MjSpec:
        """The task's MJCF as a spec; subclasses may edit it before compilation."""
        if not self.xml_file:
            raise TypeError(f"{type(self).__name__} must set xml_file to an MJCF file in {ASSETS}")
        return mujoco.MjSpec.from_file(str(ASSETS / self.xml_file))

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        idx = mujoco.mj_name2id(self.model, kind, name)
        if idx < 0:
            raise ValueError(f"{self.xml_file}: no {kind.name[6:].lower()} named {name!r}")
        return idx

    def _resolve_ranges(self, extra: dict) -> dict[str, tuple[float, float]]:
        """The class's ``ranges`` with ``config.extra``'s overrides, validated."""
        name = type(self).__name__
        missing = [k for k in self.hidden_variables if k not in type(self).ranges]
        if missing:
            raise TypeError(f"{name}.hidden_variables names {missing}, which are not in {name}.ranges")
        unknown = sorted(set(extra) - set(type(self).ranges))
        if unknown:
            raise ValueError(
                f"unknown config.extra keys for {name}: {unknown}; expected some of {sorted(type(self).ranges)} "
                f"(see the task's docstring for their units)"
            )
        ranges = {}
        for key, default in type(self).ranges.items():
            value = extra.get(key, default)
            try:
                low, high = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(
                    f"config.extra[{key!r}] must be a (low, high) pair of numbers; got {value!r}"
                ) from None
            if not (np.isfinite(low) and np.isfinite(high) and low <= high):
                raise ValueError(f"config.extra[{key!r}] must be finite with low <= high; got {(low, high)}")
            ranges[key] = (low, high)
        return ranges

    def _draw_sample(self, options: dict | None) -> dict[str, float]:
        """Every variable of ``ranges`` drawn in order, then ``options["hidden"]`` applied (validated)."""
        sample = {k: float(self.np_random.uniform(lo, hi)) for k, (lo, hi) in self.ranges.items()}
        options = {} if options is None else options
        if not isinstance(options, dict) or set(options) - {"hidden"}:
            raise ValueError(
                f"reset options must be a dict with at most the key 'hidden'; got {options!r}. "
                f"Set hidden variables with options={{'hidden': {{name: value}}}}"
            )
        overrides = options.get("hidden", {})
        if not isinstance(overrides, dict):
            raise ValueError(f"options['hidden'] must be a dict name -> value; got {overrides!r}")
        unknown = sorted(set(overrides) - set(self.hidden_variables))
        if unknown:
            raise ValueError(
                f"unknown hidden variables for {type(self).__name__}: {unknown}; expected some of "
                f"{list(self.hidden_variables)}"
            )
        for key, value in overrides.items():
            space = self.hidden_space[key]
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"hidden variable {key!r} must be a number; got {value!r}") from None
            if not space.contains(np.asarray(v, dtype=space.dtype)):
                raise ValueError(
                    f"hidden variable {key!r} must lie in [{space.low}, {space.high}]; got {v}. "
                    f"Widen the range with config.extra[{key!r}] = (low, high) if you need it"
                )
            sample[key] = v
        return sample

    def _make_observation_space(self) -> spaces.Dict:
        cfg = self.config
        h, w = cfg.tactile_shape
        thickness_mm = 1000.0 * self.pads["left"].thickness
        keys = {}
        if cfg.rgb:
            keys["rgb"] = spaces.Box(0, 255, (cfg.image_size, cfg.image_size, 3), np.uint8)
        if cfg.tactile:
            for side in ("left", "right"):
                keys[f"tactile_{side}"] = spaces.Box(0, 255, (h, w, 3), np.uint8)
                keys[f"tactile_depth_{side}"] = spaces.Box(0.0, thickness_mm, (h, w), np.float32)
                keys[f"tactile_shear_{side}"] = spaces.Box(-MAX_SHEAR_MM, MAX_SHEAR_MM, (h, w, 2), np.float32)
        keys["proprio"] = spaces.Box(-np.inf, np.inf, (PROPRIO_DIM,), np.float32)
        return spaces.Dict(keys)

    # ----------------------------------------------------------------- gripper helpers for tasks
    def set_hand_pose(self, pos, quat, gap: float) -> None:
        """Place the hand (and its mocap target) at ``pos``/``quat`` with the pads ``gap`` m apart."""
        half = float(np.clip(gap / 2.0, MIN_HALF_GAP, MAX_GAP / 2.0))
        q = self._hand_qpos
        self.data.qpos[q : q + 3] = pos
        self.data.qpos[q + 3 : q + 7] = quat
        self.data.qvel[self._hand_qvel : self._hand_qvel + 6] = 0.0
        self.data.mocap_pos[self._mocap] = pos
        self.data.mocap_quat[self._mocap] = quat
        self._target_pos = np.array(pos, dtype=np.float64)
        self._target_quat = canonical(np.array(quat, dtype=np.float64))
        self.data.qpos[self._finger_qpos] = half
        self.data.ctrl[self._finger_act] = half

    @property
    def hand_pos(self) -> np.ndarray:
        return self.data.qpos[self._hand_qpos : self._hand_qpos + 3].copy()

    @property
    def hand_quat(self) -> np.ndarray:
        return self.data.qpos[self._hand_qpos + 3 : self._hand_qpos + 7].copy()

    @property
    def target_pos(self) -> np.ndarray:
        """The commanded hand position (m, world): what the actions integrate."""
        return self._target_pos.copy()

    @property
    def target_quat(self) -> np.ndarray:
        """The commanded hand orientation (quaternion w, x, y, z)."""
        return self._target_quat.copy()

    @property
    def hidden(self) -> dict[str, float]:
        """This episode's hidden variables (name -> value)."""
        return {k: self.sample[k] for k in self.hidden_variables}

    @property
    def gap(self) -> float:
        return float(self.data.qpos[self._finger_qpos].sum())

    @property
    def gap_velocity(self) -> float:
        """Rate of change of the gap (m/s; ``proprio[14]``)."""
        return float(self.data.qvel[self._finger_qvel].sum())

    def contact_partners(self, geoms) -> set[int]:
        """Ids of the geoms in contact with any geom id in ``geoms`` (a set), in the current state."""
        partners = set()
        for g1, g2 in self.data.contact.geom[: self.data.ncon].tolist():
            if g1 in geoms:
                partners.add(g2)
            if g2 in geoms:
                partners.add(g1)
        return partners

    def pads_touching(self, geoms) -> tuple[bool, bool]:
        """Whether the left and the right gel pad touch any geom id in ``geoms`` (a set)."""
        partners = self.contact_partners(geoms)
        return self.pads["left"].geom_id in partners, self.pads["right"].geom_id in partners

    # ----------------------------------------------------------------- hooks
    def _reset_task(self) -> None:
        """Build the episode's scene from ``self.sample`` (and further draws from ``self.np_random``)."""
        raise NotImplementedError

    def _is_success(self) -> bool:
        raise NotImplementedError

    def _dense_reward(self) -> float:
        raise NotImplementedError

    def privileged_state(self) -> dict:
        """Simulator state the scripted expert may read; not part of the observation."""
        raise NotImplementedError

    # ----------------------------------------------------------------- Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.sample = self._draw_sample(options)
        mujoco.mj_resetData(self.model, self.data)
        self._reset_task()
        mujoco.mj_forward(self.model, self.data)
        if self.settle_steps:
            mujoco.mj_step(self.model, self.data, nstep=self.settle_steps)
        self._capture_touch(reset=True)
        self._divergences = self._divergence_count()
        self._needs_reset = False
        self._sync_geometry()
        self._obs = self._get_obs()
        return self._obs, {"is_success": bool(self._is_success()), "hidden": self.hidden}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the simulation diverged: call reset()")
        action = self._check_action(action)
        self._apply_action(action)
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
        self._capture_touch()
        # (A NaN or an infinity makes the sum non-finite; MuJoCo flags positions beyond 1e10 itself. A
        # Python sum of the few positions is cheaper than NumPy's call.)
        unstable = self._divergence_count() > self._divergences or not math.isfinite(sum(self.data.qpos.tolist()))
        if unstable:
            self._needs_reset = True
            info = {"is_success": False, "sim_unstable": True}
            return {k: v.copy() for k, v in self._obs.items()}, 0.0, False, True, info
        self._sync_geometry()
        self._obs = self._get_obs()
        success = bool(self._is_success())
        if self.config.reward_type == "sparse":
            reward = 1.0 if success else 0.0
        else:
            reward = 1.0 if success else float(self._dense_reward())
        return self._obs, reward, success, False, {"is_success": success, "sim_unstable": False}

    def render(self):
        """An RGB frame for videos: the camera image beside both tactile images (rgb_array mode)."""
        if self.render_mode != "rgb_array" or self._obs is None:
            return None
        return compose_frame(self._obs)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------- internals
    def _check_action(self, action) -> list[float]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (7,):
            raise ValueError(
                f"action must have shape (7,) (translation 3, rotation 3, gripper 1); got shape {a.shape}"
            )
        values = a.tolist()  # seven Python floats: cheaper to check and clip than NumPy calls
        if not all(map(math.isfinite, values)):
            raise ValueError(f"action must be finite; got {values} (NaN or infinity): the step was not taken")
        return [min(max(v, -1.0), 1.0) for v in values]  # clipped to [-1, 1]

    def _apply_action(self, a: list[float]) -> None:
        """Moves the commanded target by the (checked) action ``a``. The elementwise arithmetic is on
        Python floats, the same IEEE operations as NumPy's without their calls; the dot products stay
        NumPy's (``x.dot(x)`` and ``@`` call BLAS, whose summation order Python cannot repeat)."""
        cfg = self.config
        q = self._hand_qpos
        qpos = self.data.qpos
        hand_pos, hand_quat = qpos[q : q + 3], qpos[q + 3 : q + 7]  # views, read only
        # Anti-windup first: the target is kept within the controller's error limit of the measured
        # pose (a blocked hand's target does not run away); then the commanded increment.
        # (Norms as math.sqrt(x . x): what np.linalg.norm computes for a vector, without its overhead.)
        error = self._target_pos - hand_pos
        norm = math.sqrt(error.dot(error))
        if norm > MAX_TRACKING_ERROR:
            self._target_pos = hand_pos + error * (MAX_TRACKING_ERROR / norm)
        rot_error = quat_error(self._target_quat, hand_quat)  # (3,) rotation vector
        angle = math.sqrt(rot_error.dot(rot_error))
        if angle > MAX_TRACKING_ROTATION:
            self._target_quat = quat_mul(rotvec_to_quat(rot_error * (MAX_TRACKING_ROTATION / angle)), hand_quat)
        # target + delta, then clipped to the workspace as np.maximum and np.minimum do (an equal bound,
        # a zero of the other sign, is the result)
        step, low, high = cfg.max_translation, self.workspace_low.tolist(), self.workspace_high.tolist()
        target = []
        for t, v, lo, hi in zip(self._target_pos.tolist(), a[:3], low, high):
            t = t + v * step
            t = t if t > lo else lo
            target.append(t if t < hi else hi)
        self._target_pos = np.array(target)
        turn = cfg.max_rotation
        quat = quat_mul(rotvec_to_quat(np.array([a[3] * turn, a[4] * turn, a[5] * turn])), self._target_quat)
        self._target_quat = canonical(quat / math.sqrt(quat.dot(quat)))
        self.data.mocap_pos[self._mocap] = self._target_pos
        self.data.mocap_quat[self._mocap] = self._target_quat
        half = MIN_HALF_GAP + (MAX_GAP / 2.0 - MIN_HALF_GAP) * (1.0 - a[6]) / 2.0
        ctrl = self.data.ctrl
        for actuator in self._finger_act:
            ctrl[actuator] = half

    def _sync_geometry(self) -> None:
        """Poses and contacts of the state after the last sub-step (mj_step leaves those of the
        state before it), so that camera, tactile rays and success checks all see the same state."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)

    def _capture_touch(self, reset: bool = False) -> None:
        """The pads' contact forces, measured right after the sub-steps (before ``_sync_geometry``
        replaces the contact list); at reset also the shear fields' anchors."""
        if not self.config.tactile:
            return
        if reset:
            self._shear.reset()
        self._gel.capture(self.model, self.data)

    def _divergence_count(self) -> int:
        """How often MuJoCo found NaN, infinite or huge positions, velocities or accelerations (it
        then resets the state by itself, so the count is the only trace)."""
        number = self._warning_number.tolist()
        return sum(number[i] for i in _DIVERGENCE_INDEX)

    def _get_obs(self) -> dict:
        cfg = self.config
        obs = {}
        if cfg.rgb:
            if self._renderer is None:
                self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, cfg.image_size)
                self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, cfg.image_size)
                self._renderer = mujoco.Renderer(self.model, cfg.image_size, cfg.image_size)
            self._renderer.update_scene(self.data, self._camera)
            obs["rgb"] = self._renderer.render()
        if cfg.tactile:
            depth = self._gel.read(self.model, self.data)  # (2, h, w): left, right
            shear = self._shear.update(self.data, depth, self._gel.contact_pixels)
            images = self._shader.render(depth, self.np_random, shear)
            for p, (image_key, depth_key, shear_key) in enumerate(self._tactile_keys):
                obs[image_key], obs[depth_key], obs[shear_key] = images[p], depth[p], shear[p]
        obs["proprio"] = self._proprio()
        return obs

    def _proprio(self) -> np.ndarray:
        # Python floats (the same doubles; a few list operations are cheaper than NumPy calls).
        q, v, left, right, left_v, right_v = self._proprio_index
        qpos, qvel = self.data.qpos.tolist(), self.data.qvel.tolist()
        pose = qpos[q : q + 7]
        if pose[3] < 0:  # canonical(): w >= 0
            pose[3:7] = [-x for x in pose[3:7]]
        return np.array([*pose, qpos[left] + qpos[right], *qvel[v : v + 6], qvel[left_v] + qvel[right_v],
                         *self._target_pos.tolist(), *self._target_quat.tolist()], np.float32)  # (22,): target_quat kept canonical


def compose_frame(obs: dict) -> np.ndarray:
    """Camera image with the left and right tactile images stacked beside it, (S, S + S/2, 3) uint8;
    each tactile image keeps its aspect (GelSight Mini: 18.6 x 14.3 mm), centred in its S/2 square."""
    rgb = obs["rgb"]
    size = rgb.shape[0]
    if "tactile_left" not in obs:
        return rgb
    half = size // 2
    column = np.zeros((size, half, 3), np.uint8)
    for i, side in enumerate(("left", "right")):
        image = obs[f"tactile_{side}"]
        h, w = image.shape[:2]
        th, tw = (half, max(1, round(half * w / h))) if h >= w else (max(1, round(half * h / w)), half)
        tile = cv2.resize(image, (tw, th), interpolation=cv2.INTER_AREA)
        r0, c0 = i * half + (half - th) // 2, (half - tw) // 2
        column[r0 : r0 + th, c0 : c0 + tw] = tile
    return np.concatenate([rgb, column], axis=1)
