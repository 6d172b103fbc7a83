"""Scripted experts: phase machines that feel, with action noise.

An expert is called with an observation and returns an action; ``reset()`` starts a new episode.
What it may read (suite v1):
- touch only from the observation it is given: the tactile images, indentation maps and shear
  fields (``tactile_*`` keys);
- from the simulator (``env.unwrapped.privileged_state()``), only what the camera sees: object
  poses and geometry, never a hidden variable;
- the hand's measured pose and the controller's commanded target.

``touch=False`` makes the touch-blind variant: it never reads a ``tactile_*`` key and acts on its
prior where the full expert would act on what it feels. Fed ``envs.blank_touch(obs)``, the full
expert must behave like it (``tests/envs/test_suite_v1.py``): that is how we check that touch
reaches the expert only through the observation. Gaussian noise of standard deviation ``noise``
(action units) is added to the six motion dimensions, never to the gripper; ``intended`` keeps
the last action before the noise. Demonstrations execute the noisy action and record the intended
one (DART, Laskey et al. 2017): the noise widens the states a demonstration visits, and the label
stays the expert's choice in each of them, not a draw of noise no observation can predict.
"""

from __future__ import annotations

import numpy as np

from envs.base import VisuoTactileEnv
from envs.rotations import quat_error

#: m/s: below this gap velocity the fingers count as stopped (closing, they stop within 3 steps).
FINGERS_SETTLED = 0.005


class ScriptedExpert:
    """Base of the task experts. Subclasses implement ``_plan()`` (called on reset) and ``act()``."""

    #: Proportional gain from pose error to action (per step, in units of the step limits).
    gain: float = 1.0

    def __init__(self, env, noise: float = 0.1, seed: int | None = None, touch: bool = True):
        self.env: VisuoTactileEnv = env.unwrapped
        self.touch = bool(touch)
        if noise < 0:
            raise ValueError(f"expert noise must be >= 0, got {noise}")
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)
        self.phase = 0
        self.t = 0
        #: The last call's action before the noise (what demonstrations record: DART's label).
        self.intended = np.zeros(7, dtype=np.float32)

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (call after ``env.reset``)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.phase = 0
        self.t = 0
        self._plan()

    def __call__(self, obs) -> np.ndarray:
        action = np.asarray(self.act(obs), dtype=np.float64)
        self.t += 1
        self.intended = np.clip(action, -1.0, 1.0).astype(np.float32)
        if self.noise > 0:
            action[:6] += self.rng.normal(0.0, self.noise, 6)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    # ----------------------------------------------------------------- for subclasses
    def _plan(self) -> None:
        """Read the new episode's privileged state."""

    def act(self, obs) -> np.ndarray:
        raise NotImplementedError

    def next_phase(self) -> None:
        self.phase += 1
        self._phase_start = self.t

    @property
    def phase_steps(self) -> int:
        """Steps spent in the current phase."""
        return self.t - getattr(self, "_phase_start", 0)

    def servo(self, pos, quat, gripper: float, max_speed: float = 1.0) -> np.ndarray:
        """Action moving the commanded pose towards ``pos``/``quat`` (world), saturated at ``max_speed``.

        It servos the controller's target (``env.target_pos``, what the actions integrate), not
        the measured pose, so that a lagging or loaded hand does not make the target wind up."""
        cfg = self.env.config
        action = np.zeros(7)
        action[:3] = self.gain * (np.asarray(pos) - self.env.target_pos) / cfg.max_translation
        if quat is not None:
            action[3:6] = self.gain * quat_error(np.asarray(quat), self.env.target_quat) / cfg.max_rotation
        for part in (slice(0, 3), slice(3, 6)):
            norm = np.linalg.norm(action[part])
            if norm > max_speed:
                action[part] *= max_speed / norm
        action[6] = gripper
        return action

    def fingers_settled(self) -> bool:
        """Whether the fingers, commanded at least two steps ago in this phase, have stopped
        (``|gap velocity|`` < ``FINGERS_SETTLED``): a closing grasp holds, an opening one is open.
        Waits end on this observed event rather than on a step count, so that what the expert does
        next is a function of what a policy sees."""
        return self.phase_steps >= 2 and abs(self.env.gap_velocity) < FINGERS_SETTLED

    def at(self, pos, quat=None, tol: float = 0.004, rot_tol: float = 0.04) -> bool:
        """Whether the hand is within ``tol`` m (and ``rot_tol`` rad) of a pose."""
        close = np.linalg.norm(np.asarray(pos) - self.env.hand_pos) < tol
        if quat is not None:
            close = close and np.linalg.norm(quat_error(np.asarray(quat), self.env.hand_quat)) < rot_tol
        return bool(close)
