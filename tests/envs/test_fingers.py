"""The finger servo law (``envs/base.py``, ``envs/assets/common.xml``): the gripper action sets each
finger's target half-gap, linear from 45 mm (a = -1, open) to its 0.5 mm stop (a = +1, closed); each
finger is a position servo of 1500 N/m capped at 40 N, so a free finger settles on its target and a
blocked one squeezes with ``min(1500 * (half-gap - target), 40)`` N. The constants below are the
documented ones, not read from the model."""

import mujoco
import numpy as np
import pytest

from tests.envs.test_tactile import ProbeEnv, hold

KP = 1500.0  # N/m
MAX_FORCE = 40.0  # N
OPEN_HALF, CLOSED_HALF = 0.045, 0.0005  # m


def target_half_gap(a: float) -> float:
    a = min(max(float(np.float32(a)), -1.0), 1.0)  # actions are float32, clipped to [-1, 1]
    return CLOSED_HALF + (OPEN_HALF - CLOSED_HALF) * (1.0 - a) / 2.0


def servo_force(target: float, half_gap: float) -> float:
    """The force along each finger's joint, positive opening."""
    return float(np.clip(KP * (target - half_gap), -MAX_FORCE, MAX_FORCE))


def fresh_forces(env) -> np.ndarray:
    """The actuators' forces in the current state (``mj_forward`` on a copy: ``env.data`` keeps those
    of the state before the last sub-step)."""
    data = mujoco.MjData(env.model)
    mujoco.mj_copyData(data, env.model, env.data)
    mujoco.mj_forward(env.model, data)
    return data.actuator_force[env._finger_act].copy()


@pytest.mark.parametrize("a", [-1.0, -0.2, 0.0, 0.6, 1.0, 3.0])
def test_a_free_finger_settles_on_the_commanded_half_gap(tmp_path, a):
    env = ProbeEnv(tmp_path, (0.003, 0.003, 0.003), (0.0, 0.0, -0.2))  # nothing between the fingers
    env.reset(seed=0)
    hold(env, a, steps=1)
    np.testing.assert_array_equal(env.data.ctrl[env._finger_act], [target_half_gap(a)] * 2)
    # Mid-motion the force is the servo's: KP times the error, capped.
    q = env.data.qpos[env._finger_qpos]
    np.testing.assert_allclose(fresh_forces(env), [servo_force(target_half_gap(a), x) for x in q], rtol=1e-9, atol=1e-9)
    hold(env, a, steps=10)
    np.testing.assert_allclose(env.data.qpos[env._finger_qpos], [target_half_gap(a)] * 2, atol=1e-6)
    assert env.gap == pytest.approx(2 * target_half_gap(a), abs=2e-6)
    assert abs(env.gap_velocity) < 1e-4


def test_a_blocked_finger_squeezes_with_the_servo_force_capped_at_40_newtons(tmp_path):
    squeezes = {}
    for half_width in (0.015, 0.035):  # blocks 30 and 70 mm wide between the pads
        env = ProbeEnv(tmp_path, (0.005, half_width, 0.005), (0.0, 0.0, 0.0))
        env.reset(seed=0)
        for a in (0.5, 0.75, 1.0):
            hold(env, a, steps=30)  # settled: no velocity, so no damping force
            q = env.data.qpos[env._finger_qpos]
            assert (q > target_half_gap(a) + 1e-3).all(), q  # the block stops both fingers short
            expected = [-servo_force(target_half_gap(a), x) for x in q]  # squeeze = closing force
            np.testing.assert_allclose(-fresh_forces(env), expected, rtol=1e-9)
            # What the pads feel is that squeeze (the gel's measured normal force).
            felt = [env.pads[side].normal_force for side in ("left", "right")]
            np.testing.assert_allclose(felt, expected, rtol=1e-6)
            squeezes[half_width, a] = felt[0]
    # The force grows with the command until the cap.
    assert squeezes[0.015, 0.5] < squeezes[0.015, 0.75] < squeezes[0.015, 1.0] < MAX_FORCE
    assert squeezes[0.035, 0.5] < MAX_FORCE
    assert squeezes[0.035, 0.75] == pytest.approx(MAX_FORCE) and squeezes[0.035, 1.0] == pytest.approx(MAX_FORCE)
